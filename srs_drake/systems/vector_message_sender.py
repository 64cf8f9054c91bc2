"""VectorMessageSender: named vector inputs as one lcmt_scope message."""

from __future__ import annotations

from drake import lcmt_scope
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from srs_drake.plant.lcm_messages import scope_message


class VectorMessageSender(LeafSystem):
    """Concatenates its vector inputs (in the order given) into an lcmt_scope message,
    utime = the simulator's time, for an LcmPublisherSystem (Python serializer); the
    link between srs-drake's own processes (the reaction, the pose command).
    VectorMessageReceiver takes it apart with the same fields.

    .. pydrake_system::

        name: VectorMessageSender
        input_ports:
        - (one per field)
        output_ports:
        - lcmt_scope
    """

    def __init__(self, fields: dict[str, int]):
        super().__init__()
        self._ports = [self.DeclareVectorInputPort(n, int(k)) for n, k in fields.items()]
        self.DeclareAbstractOutputPort(
            "lcmt_scope", lambda: AbstractValue.Make(lcmt_scope()), self._calc
        )

    def _calc(self, context, output):
        values = [x for port in self._ports for x in port.Eval(context)]
        output.set_value(scope_message(round(context.get_time() * 1e6), values))
