"""Filter queue: a library FIFO between two stream units whose head item is dropped when the
consumer does not need it.

The dataflow part's units see every link item (one pass per link, paper Sec. 4.2 "data
reuse"), but not every unit needs every item: an item's meta.mask says which units do. The
queue keeps the producer going (it takes items as long as the FIFO has room) and the consumer
sees only the items it needs, in the order they came.

Ports:
    i     In  stream of `layout`: items from the producer (taken while the FIFO has room)
    o     Out stream of `layout`: the kept items, in order; valid holds until ready and the
              payload is stable meanwhile (the FIFO's head does not move)
    keep  In  1 bit, given by the owner as a function of o.payload (the head item, valid
              whenever the queue is not empty): 1 = offer it on o, 0 = drop it
    busy  Out the queue holds an item (kept or about to be dropped)

Latency: the SyncFIFO's, one cycle from i to o; a dropped item leaves the head in one cycle.
Nothing is lost, duplicated or reordered among the kept items for any stalls on i or o, and
no dropped item is offered (sim/formal.py, harness filter_queue, k-induction).
"""
from amaranth.hdl import Module, Shape, Value
from amaranth.lib import fifo, stream, wiring
from amaranth.lib.wiring import In, Out


class FilterQueue(wiring.Component):
    """i -> lib.fifo.SyncFIFO of `depth` items -> o, the head dropped where keep is 0 (module
    docstring: ports, latency). layout: the payload shape of i and o. `queue` (the FIFO) is
    made here so that a formal harness may put a seen copy in its place before elaboration."""

    def __init__(self, layout, depth):
        self.layout, self.depth = layout, depth
        super().__init__({
            "i": In(stream.Signature(layout)),
            "o": Out(stream.Signature(layout)),
            "keep": In(1),
            "busy": Out(1),
        })
        self.queue = fifo.SyncFIFO(width=Shape.cast(layout).width, depth=depth)

    def elaborate(self, platform):
        m = Module()
        m.submodules.queue = q = self.queue
        m.d.comb += [
            q.w_data.eq(Value.cast(self.i.payload)), q.w_en.eq(self.i.valid),
            self.i.ready.eq(q.w_rdy),
            self.o.payload.eq(q.r_data), self.o.valid.eq(q.r_rdy & self.keep),
            q.r_en.eq(self.o.ready | ~self.keep),       # a dropped head leaves without ready
            self.busy.eq(q.r_rdy),
        ]
        return m
