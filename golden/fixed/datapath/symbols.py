"""Register names shared by the fixed model and the RTL: vectors x0..x2, matrices X00..X22."""


def vec(name):
    return [f"{name}{j}" for j in range(3)]


def mat(name):
    return [[f"{name}{j}{k}" for k in range(3)] for j in range(3)]


def flat(m):
    return [x for row in m for x in row]
