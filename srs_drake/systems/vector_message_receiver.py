"""VectorMessageReceiver: an lcmt_scope message back into named vectors, with its age."""

from __future__ import annotations

import math

import numpy as np
from drake import lcmt_scope
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem


class VectorMessageReceiver(LeafSystem):
    """Polls the newest lcmt_scope (from an LcmSubscriberSystem, Python messages) every
    `poll` seconds; a new message (new utime) of the expected size is held and its fields
    are the outputs (the `initial` values before the first); `age` is the time since the
    last good message arrived (inf before), so the reader can tell a live link from a
    dead one. A message of the wrong size, or with a non-finite value, is not used (and
    counted in `rejected`).

    .. pydrake_system::

        name: VectorMessageReceiver
        input_ports:
        - lcmt_scope
        output_ports:
        - (one per field)
        - age
        - rejected
    """

    def __init__(self, fields: dict[str, int], initial=None, poll: float = 1e-3):
        super().__init__()
        self._sizes = {n: int(k) for n, k in fields.items()}
        n = sum(self._sizes.values())
        initial = np.zeros(n) if initial is None else np.asarray(initial, float)
        if initial.shape != (n,):
            raise ValueError(f"initial has {initial.size} values, the fields {n}")
        self._msg = self.DeclareAbstractInputPort("lcmt_scope", AbstractValue.Make(lcmt_scope()))
        self._values = self.DeclareDiscreteState(BasicVector(initial))
        # [utime of the held message, arrival time, rejected]
        self._meta = self.DeclareDiscreteState(BasicVector([-1.0, -math.inf, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(poll, 0.0, self._update)
        start = 0
        for name, k in self._sizes.items():
            self.DeclareVectorOutputPort(
                name,
                k,
                lambda c, o, a=start, b=start + k: o.SetFromVector(
                    c.get_discrete_state(self._values).value()[a:b]
                ),
                {self.discrete_state_ticket(self._values)},
            )
            start += k
        self.DeclareVectorOutputPort(
            "age", 1, self._calc_age, {self.time_ticket(), self.discrete_state_ticket(self._meta)}
        )
        self.DeclareVectorOutputPort(
            "rejected",
            1,
            lambda c, o: o.SetFromVector(c.get_discrete_state(self._meta).value()[2:]),
            {self.discrete_state_ticket(self._meta)},
        )
        self._size = n

    def _update(self, context, discrete_state):
        msg = self._msg.Eval(context)
        utime, arrival, rejected = context.get_discrete_state(self._meta).value()
        if msg.utime == utime or (msg.size == 0 and msg.utime == 0):
            return
        values = np.asarray(msg.value, float)
        if values.shape != (self._size,) or not np.all(np.isfinite(values)):
            discrete_state.get_mutable_vector(self._meta).SetFromVector(
                [msg.utime, arrival, rejected + 1]
            )
            return
        discrete_state.get_mutable_vector(self._values).SetFromVector(values)
        discrete_state.get_mutable_vector(self._meta).SetFromVector(
            [msg.utime, context.get_time(), rejected]
        )

    def _calc_age(self, context, output):
        output.SetFromVector([context.get_time() - context.get_discrete_state(self._meta)[1]])
