"""The host driver's simulation backend (hw/host/driver.py Corki): cocotbext-axi's AXI4-Lite
master and AXI4-Stream source / sink on the Verilog top corki_axi, so the driver's calling code
runs unchanged in a cocotb testbench (sim/tb_axi.py's `driver` test) and on the board."""
from cocotbext.axi import AxiStreamFrame


class CocotbBackend:
    """read / write / send / recv over cocotbext-axi objects (AxiLiteMaster, AxiStreamSource,
    AxiStreamSink) already attached to the DUT."""

    def __init__(self, master, source, sink):
        self.master, self.source, self.sink = master, source, sink

    async def read(self, offset):
        r = await self.master.read(int(offset), 4)
        return int.from_bytes(r.data, "little")

    async def write(self, offset, value):
        r = await self.master.write(int(offset), int(value).to_bytes(4, "little"))
        return int(r.resp)

    async def send(self, words):
        await self.source.send(AxiStreamFrame(b"".join(int(w).to_bytes(4, "little")
                                                       for w in words)))

    async def recv(self):
        data = bytes((await self.sink.recv()).tdata)
        return [int.from_bytes(data[k:k + 4], "little") for k in range(0, len(data), 4)]
