// One TS-CTC step on the CPU with Pinocchio: the robot-CPU baseline of the speed-up model.
//
//   tsctc_step URDF EE_FRAME STATES.bin OUT.bin [LOCKED_JOINT ...]
//
// The same terms as golden.tsctc.control (law "paper", no Kn): forward kinematics, the
// end-effector Jacobian J and dJ/dt dq (LOCAL_WORLD_ALIGNED, classical acceleration), M (crba)
// and h (nle), M^-1 through a Cholesky factorisation, A = J M^-1 J^T + damping^2 I,
// Lambda = A^-1 (Cholesky), hx = Lambda (J M^-1 h - dJdq), e = (p_d - p; 1/2 sum R_i x R_d,i),
// de = dx_d - J dq, F = Lambda (ddx_d + Kp e + Kv de) + hx, tau = J^T F.
// STATES.bin: int64 B, int64 n, then per state doubles q (n), dq (n), p_d (3), R_d (9,
// row-major), dx_d (6), ddx_d (6), kp, kv, damping. OUT.bin: tau (B x n doubles), then the
// per-step times in ns (B doubles). Every state is timed on its own; the caller repeats the
// batch for warm caches and takes the median.
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/model.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

namespace pin = pinocchio;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

struct Target {
  Eigen::Vector3d p_d;
  Eigen::Matrix3d R_d;
  Vec6 dx_d, ddx_d;
  double kp, kv, damping;
};

// One control step -> tau (the body of the timed loop).
static Eigen::VectorXd step(const pin::Model &model, pin::Data &data, pin::FrameIndex ee,
                            const Eigen::VectorXd &q, const Eigen::VectorXd &dq,
                            const Target &t, pin::Data::Matrix6x &J) {
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(model.nv);
  pin::forwardKinematics(model, data, q, dq, zero);
  pin::updateFramePlacements(model, data);
  J.setZero();
  pin::computeJointJacobians(model, data, q);
  pin::getFrameJacobian(model, data, ee, pin::LOCAL_WORLD_ALIGNED, J);
  const Vec6 dJdq =
      pin::getFrameClassicalAcceleration(model, data, ee, pin::LOCAL_WORLD_ALIGNED).toVector();
  pin::crba(model, data, q);
  data.M.triangularView<Eigen::StrictlyLower>() =
      data.M.transpose().triangularView<Eigen::StrictlyLower>();
  const Eigen::VectorXd h = pin::nonLinearEffects(model, data, q, dq);
  Eigen::LLT<Eigen::MatrixXd> llt(data.M);
  const Eigen::MatrixXd MinvJt = llt.solve(J.transpose());          // M^-1 J^T (n x 6)
  Mat6 A = J * MinvJt;
  A.diagonal().array() += t.damping * t.damping;
  const Mat6 Lambda = A.llt().solve(Mat6::Identity());
  const Vec6 hx = Lambda * (MinvJt.transpose() * h - dJdq);
  const pin::SE3 &X = data.oMf[ee];
  Vec6 e;
  e.head<3>() = t.p_d - X.translation();
  Eigen::Vector3d eo = Eigen::Vector3d::Zero();
  for (int i = 0; i < 3; ++i) eo += X.rotation().col(i).cross(t.R_d.col(i));
  e.tail<3>() = 0.5 * eo;
  const Vec6 de = t.dx_d - J * dq;
  const Vec6 F = Lambda * (t.ddx_d + t.kp * e + t.kv * de) + hx;
  return J.transpose() * F;
}

int main(int argc, char **argv) {
  if (argc < 5) {
    std::cerr << "usage: tsctc_step URDF EE_FRAME STATES.bin OUT.bin [LOCKED_JOINT ...]\n";
    return 2;
  }
  pin::Model full;
  pin::urdf::buildModel(argv[1], full);
  std::vector<pin::JointIndex> locked;
  for (int k = 5; k < argc; ++k) locked.push_back(full.getJointId(argv[k]));
  pin::Model model = locked.empty()
      ? full : pin::buildReducedModel(full, locked, pin::neutral(full));
  pin::Data data(model);
  const pin::FrameIndex ee = model.getFrameId(argv[2]);
  if (ee >= model.frames.size()) {
    std::cerr << "tsctc_step: no frame " << argv[2] << "\n";
    return 2;
  }
  std::ifstream in(argv[3], std::ios::binary);
  int64_t B = 0, n = 0;
  in.read(reinterpret_cast<char *>(&B), 8);
  in.read(reinterpret_cast<char *>(&n), 8);
  if (!in || n != model.nv) {
    std::cerr << "tsctc_step: states for " << n << " joints, the model has " << model.nv << "\n";
    return 2;
  }
  const int64_t width = 2 * n + 3 + 9 + 6 + 6 + 3;
  std::vector<double> raw(B * width);
  in.read(reinterpret_cast<char *>(raw.data()), raw.size() * 8);
  std::vector<double> tau_out(B * n), ns(B);
  pin::Data::Matrix6x J(6, model.nv);
  for (int64_t b = 0; b < B; ++b) {
    const double *r = raw.data() + b * width;
    Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(r, n);
    Eigen::VectorXd dq = Eigen::Map<const Eigen::VectorXd>(r + n, n);
    Target t;
    t.p_d = Eigen::Map<const Eigen::Vector3d>(r + 2 * n);
    t.R_d = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(r + 2 * n + 3);
    t.dx_d = Eigen::Map<const Vec6>(r + 2 * n + 12);
    t.ddx_d = Eigen::Map<const Vec6>(r + 2 * n + 18);
    t.kp = r[2 * n + 24];
    t.kv = r[2 * n + 25];
    t.damping = r[2 * n + 26];
    const auto t0 = std::chrono::steady_clock::now();
    const Eigen::VectorXd tau = step(model, data, ee, q, dq, t, J);
    const auto t1 = std::chrono::steady_clock::now();
    ns[b] = std::chrono::duration<double, std::nano>(t1 - t0).count();
    for (int64_t i = 0; i < n; ++i) tau_out[b * n + i] = tau[i];
  }
  std::ofstream out(argv[4], std::ios::binary);
  out.write(reinterpret_cast<const char *>(tau_out.data()), tau_out.size() * 8);
  out.write(reinterpret_cast<const char *>(ns.data()), ns.size() * 8);
  return out ? 0 : 1;
}
