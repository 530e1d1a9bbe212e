"""Topology of a network: one pressure source, actuators, tubes between any two nodes.

The paper's chain (tube 1 from the source to actuator 1, tube i from actuator i-1 to
actuator i) is :meth:`Topology.chain`; branched networks, loops and several tubes into one
actuator are the same code: the ODE only needs the incidence of tubes on actuators.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

#: Name of the source node (the input pressure) in tube endpoints.
SOURCE = "source"


class TopologyError(ValueError):
    """The network is malformed (unknown node, self-loop, disconnected actuator...)."""


@dataclass(frozen=True, kw_only=True)
class Topology:
    """Nodes and tubes of a network.

    Parameters
    ----------
    actuators : tuple of str
        Actuator names, in the order of every per-actuator array (n_act,).
    tubes : tuple of (str, str)
        ``(from, to)`` node names per tube (n_tube,); ``"source"`` is the input. Positive
        flow runs from ``from`` to ``to``.
    tube_names : tuple of str, optional
        Tube labels; default ``t1, t2, ...``.

    Attributes
    ----------
    incidence : ndarray, shape (n_act, n_tube)
        +1 where the tube enters the actuator (its ``to`` node), -1 where it leaves it, so
        that ``dV/dT = incidence @ Q``.
    source_sign : ndarray, shape (n_tube,)
        +1 for a tube leaving the source, -1 for one entering it, 0 otherwise, so that
        ``dP = source_sign * P_in - incidence.T @ P``.
    tube_from, tube_to : ndarray of int, shape (n_tube,)
        Actuator index of each end, -1 for the source.
    """

    actuators: tuple
    tubes: tuple
    tube_names: tuple = ()
    incidence: np.ndarray = field(init=False, repr=False, compare=False)
    source_sign: np.ndarray = field(init=False, repr=False, compare=False)
    tube_from: np.ndarray = field(init=False, repr=False, compare=False)
    tube_to: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        actuators = tuple(str(a) for a in self.actuators)
        tubes = tuple((str(a), str(b)) for a, b in self.tubes)
        if not actuators:
            raise TopologyError("a network needs at least one actuator.")
        if not tubes:
            raise TopologyError("a network needs at least one tube.")
        if SOURCE in actuators:
            raise TopologyError(f"`{SOURCE}` is reserved for the input node; rename the actuator.")
        if len(set(actuators)) != len(actuators):
            raise TopologyError(f"actuator names must be unique, got {list(actuators)}.")
        names = tuple(str(n) for n in self.tube_names) or tuple(f"t{k + 1}" for k in range(len(tubes)))
        if len(names) != len(tubes) or len(set(names)) != len(names):
            raise TopologyError("`tube_names` must be unique, one per tube.")
        index = {name: k for k, name in enumerate(actuators)}
        index[SOURCE] = -1
        ends = np.empty((2, len(tubes)), dtype=np.int64)
        for e, (a, b) in enumerate(tubes):
            for side, node in enumerate((a, b)):
                if node not in index:
                    raise TopologyError(f"tube {names[e]!r} names unknown node {node!r}; "
                                        f"nodes are {[SOURCE, *actuators]}.")
                ends[side, e] = index[node]
            if a == b:
                raise TopologyError(f"tube {names[e]!r} joins node {a!r} to itself.")
        incidence = np.zeros((len(actuators), len(tubes)))
        source_sign = np.zeros(len(tubes))
        for e in range(len(tubes)):
            i, j = ends[:, e]
            if i >= 0:
                incidence[i, e] -= 1.0
            else:
                source_sign[e] = 1.0
            if j >= 0:
                incidence[j, e] += 1.0
            else:
                source_sign[e] = -1.0
        unreached = _unreached(len(actuators), ends)
        if unreached:
            raise TopologyError("actuator(s) " + ", ".join(repr(actuators[k]) for k in unreached)
                                + " not connected to the source by any path of tubes.")
        for array in (incidence, source_sign, ends):
            array.setflags(write=False)
        for key, value in (("actuators", actuators), ("tubes", tubes), ("tube_names", names),
                           ("incidence", incidence), ("source_sign", source_sign),
                           ("tube_from", ends[0]), ("tube_to", ends[1])):
            object.__setattr__(self, key, value)

    @property
    def n_act(self) -> int:
        """Number of actuators."""
        return len(self.actuators)

    @property
    def n_tube(self) -> int:
        """Number of tubes."""
        return len(self.tubes)

    @classmethod
    def chain(cls, n_act: int, names=None) -> "Topology":
        """The paper's chain: source -> a1 -> a2 -> ... -> a{n_act}.

        Parameters
        ----------
        n_act : int
            Number of actuators (>= 1).
        names : sequence of str, optional
            Actuator names; default ``a1 ... a{n_act}``.
        """
        if int(n_act) < 1:
            raise TopologyError(f"`n_act` must be >= 1, got {n_act!r}.")
        names = tuple(names) if names is not None else tuple(f"a{k + 1}" for k in range(n_act))
        if len(names) != n_act:
            raise TopologyError("`names` must have one entry per actuator.")
        nodes = (SOURCE, *names)
        return cls(actuators=names, tubes=tuple(zip(nodes[:-1], nodes[1:])))

    def to_dict(self) -> dict:
        """Plain-data description (actuator names and tubes with their ends)."""
        return {"actuators": list(self.actuators),
                "tubes": [{"name": n, "from": a, "to": b}
                          for n, (a, b) in zip(self.tube_names, self.tubes)]}


def _unreached(n_act: int, ends: np.ndarray) -> list[int]:
    """Actuators without a path to the source (index -1) in the undirected tube graph."""
    neighbours = {k: [] for k in range(-1, n_act)}
    for i, j in ends.T:
        neighbours[int(i)].append(int(j))
        neighbours[int(j)].append(int(i))
    seen, todo = {-1}, deque([-1])
    while todo:
        for nxt in neighbours[todo.popleft()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return [k for k in range(n_act) if k not in seen]
