"""Data exchange and the two coupling algorithms for one communication step.

The fast path: all 64-bit float outputs the master needs (connected or recorded; an array
takes one slot per element) live in one vector ``Y``, all connected 64-bit float inputs in
one vector ``U``; each FMU reads its outputs straight into its slice of ``Y`` and sets its
inputs straight from its slice of ``U`` (ctypes arrays sharing the numpy buffers, through
the ``(function, args)`` pairs of the slave interface), and a connection is an index from
``U`` into ``Y`` (with ``U = factor * Y[src] + offset`` where the connection converts).
Where the inputs of a component are fed, in order and unconverted, by consecutive entries
of ``Y`` (the standard system: v0, v0_dot, v0_ddot, v0_dddot of the building), the
component sets them directly from that slice of ``Y`` and nothing is copied.

Every other connection (integers, booleans, strings, binaries, enumerations, 32-bit
floats, mapping transformations) is a typed link: its source value is read by name after
the source steps, converted, and set by name on the destination.

Jacobi (:meth:`Coupler.jacobi_stepper`): every input is set from the outputs at the start
of the step, t_n, then every FMU steps [t_n, t_n + h]. Gauss-Seidel
(:meth:`Coupler.gauss_seidel_stepper`): the FMUs step one after the other in the order of
the connection graph, each after setting its inputs from the latest outputs -- those of
t_n + h for components already stepped, of t_n for the others (inside a cycle).

Taylor data under Gauss-Seidel: inputs declared as time derivatives of one another (FMI's
``derivative`` attribute, e.g. CableCar's v0, v0_dot, v0_ddot, v0_dddot) are the Taylor
coefficients of one signal about the start of the consumer's step. A producer stepped
before the consumer delivers them at t_n + h; the consumer then gets them re-expanded
about t_n: u_j(t_n) = sum_k (-h)^k / k! u_(j+k)(t_n + h) -- the same polynomial, so the
consumer integrates its step with data of the same order as under Jacobi.

A step returns ``None``, or the failure ``(slave, function, status)``; a status of
:data:`~building_sway.cosim.slave.TERMINATED` is the FMU asking to end the simulation.
Warnings are logged and collected in :attr:`Coupler.warnings`.
"""

from __future__ import annotations

from ctypes import c_double, c_uint

import numpy as np

from ..errors import RunStopped
from .slave import TERMINATED, Slave
from .variables import element_names

__all__ = ["Coupler"]


def _chains(couplings) -> list[list[int]]:
    """Positions (in ``couplings``) of the inputs that form derivative chains u, u', u''..."""
    pos = {c.dest_var.name: i for i, c in enumerate(couplings) if not c.dest_var.shape}
    children = {}
    for i, c in enumerate(couplings):
        parent = c.dest_var.derivative_of
        if parent in pos and i in pos.values():
            children[parent] = c.dest_var.name
    roots = [n for n in pos if couplings[pos[n]].dest_var.derivative_of not in pos]
    out = []
    for root in roots:
        chain, name = [], root
        while name is not None:
            chain.append(pos[name])
            name = children.get(name)
        if len(chain) > 1:
            out.append(chain)
    return out


class _FloatInputs:
    """The connected 64-bit float inputs of one component: value references, source
    indices into Y, conversion, Taylor chains, and the buffer handed to the FMU (a view of
    Y or of U)."""

    def __init__(self, slave: Slave, couplings, y_index, Y: np.ndarray, U: np.ndarray,
                 lo: int):
        self.slave = slave
        self.sources = {c.source for c in couplings}
        src, factor, offset = [], [], []
        for c in couplings:
            y0 = y_index[(c.source, c.source_var.name)]
            n = c.dest_var.size
            src += range(y0, y0 + n)
            factor += [c.factor] * n
            offset += [c.offset] * n
        self.n = len(src)
        self.src = np.array(src, dtype=np.intp)
        self.factor = np.array(factor)
        self.offset = np.array(offset)
        self.transformed = bool(np.any(self.factor != 1.0) or np.any(self.offset != 0.0))
        first = np.cumsum([0] + [c.dest_var.size for c in couplings])  # element offsets
        self.chains = [[int(first[p]) for p in chain] for chain in _chains(couplings)]
        self._order = max((len(c) for c in self.chains), default=0)  # longest chain
        self.shift = False  # set by the coupler: Taylor chains re-expanded (Gauss-Seidel)
        contiguous = bool(np.all(np.diff(self.src) == 1))
        self.direct = contiguous and not self.transformed
        if self.direct:  # set straight from Y
            buf = (c_double * self.n).from_buffer(Y, int(self.src[0]) * 8)
            self.u = None
        else:
            buf = (c_double * self.n).from_buffer(U, lo * 8)
            self.u = U[lo:lo + self.n]
        self._U, self._lo = U, lo
        self.vrs = (c_uint * len(couplings))(*[c.dest_var.vr for c in couplings])
        self.call = slave.float_writer(self.vrs, self.n, buf)

    def use_shift(self) -> None:
        """Re-expand the Taylor chains (the sources step before this component)."""
        if not self.chains:
            return
        self.shift = True
        if self.direct:  # the shifted values need a buffer of their own
            self.direct = False
            self.u = self._U[self._lo:self._lo + self.n]
            buf = (c_double * self.n).from_buffer(self._U, self._lo * 8)
            self.call = self.slave.float_writer(self.vrs, self.n, buf)

    def gather(self, Y: np.ndarray, h: float = 0.0) -> None:
        if self.direct:
            return
        np.take(Y, self.src, out=self.u)
        if self.transformed:
            self.u *= self.factor
            self.u += self.offset
        if self.shift:
            u = self.u
            terms = [1.0]  # (-h)^k / k!
            for k in range(1, self._order):
                terms.append(terms[-1] * (-h / k))
            for chain in self.chains:
                vals = [float(u[p]) for p in chain]
                k_max = len(chain)
                for j in range(k_max):
                    acc = 0.0
                    for k in range(k_max - j):
                        acc += terms[k] * vals[j + k]
                    u[chain[j]] = acc


class _TypedLink:
    """A connection carried by name: any type, any conversion."""

    def __init__(self, coupling, dest: Slave):
        self.key = (coupling.source, coupling.source_var.name)
        self.dest = dest
        self.name = coupling.dest_var.name
        self.convert = coupling.convert


class Coupler:
    """Buffers and stepping of a set of slaves.

    Parameters
    ----------
    slaves : dict
        Component name -> :class:`~building_sway.cosim.slave.Slave`.
    system : System
        Gives the couplings and variables.
    extra_outputs : sequence of (component, variable name)
        Outputs to read besides the connected ones (the recorded ones).
    order : sequence of str
        Gauss-Seidel order (all components).
    """

    def __init__(self, slaves: dict[str, Slave], system, extra_outputs, order):
        self.slaves = slaves
        self.order = tuple(order)
        self.warnings: list[str] = []
        self.no_set_prior = 1
        self.system = system
        comps = system.components
        fast = [c for c in system.couplings if c.float64]  # conversions: factor, offset
        typed = [c for c in system.couplings if not c.float64]
        floats: dict[str, list[str]] = {name: [] for name in slaves}
        others: dict[str, list[str]] = {name: [] for name in slaves}
        for c in fast:
            if c.source_var.name not in floats[c.source]:
                floats[c.source].append(c.source_var.name)
        for c in typed:
            if c.source_var.name not in others[c.source]:
                others[c.source].append(c.source_var.name)
        for comp, var in extra_outputs:
            v = comps[comp].variables[var]
            target = floats if v.is_float64 else others
            if var not in target[comp]:
                target[comp].append(var)
        # output vector Y: per component a contiguous slice (an array: one slot per element)
        self.y_index: dict[tuple[str, str], int] = {}
        self.y_names: list[str] = []
        for name in self.order:
            for var in floats[name]:
                self.y_index[(name, var)] = len(self.y_names)
                self.y_names += element_names(f"{name}.{var}", comps[name].variables[var])
        self.Y = np.zeros(max(len(self.y_names), 1))
        self._out: dict[str, tuple] = {}
        #: component -> (lo, hi): its outputs in Y[lo:hi]
        self.y_slices: dict[str, tuple[int, int]] = {}
        for name in self.order:
            names = floats[name]
            if names:
                s = slaves[name]
                var = comps[name].variables
                lo = self.y_index[(name, names[0])]
                n = sum(var[v].size for v in names)
                self.y_slices[name] = (lo, lo + n)
                buf = (c_double * n).from_buffer(self.Y, lo * 8)
                vrs = (c_uint * len(names))(*[var[v].vr for v in names])
                fn, args = s.float_reader(vrs, n, buf)
                self._out[name] = (fn, args, s)
        # values of the other outputs, by (component, variable), read after each step
        self.typed_outputs = {name: tuple(v) for name, v in others.items() if v}
        self._typed_readers = {name: slaves[name].typed_reader(v)
                               for name, v in self.typed_outputs.items()}
        self.typed_values: dict[tuple[str, str], object] = {}
        for name, names in self.typed_outputs.items():
            for var in names:
                self.typed_values[(name, var)] = comps[name].variables[var].start
        # inputs: per component, from Y directly or through U; typed links
        by_dest: dict[str, list] = {name: [] for name in slaves}
        for c in fast:
            by_dest[c.dest].append(c)
        self.U = np.zeros(max(sum(c.dest_var.size for v in by_dest.values() for c in v), 1))
        self._in: dict[str, _FloatInputs] = {}
        pos = 0
        for name in self.order:
            if by_dest[name]:
                self._in[name] = _FloatInputs(slaves[name], by_dest[name], self.y_index,
                                              self.Y, self.U, pos)
                pos += self._in[name].n
        self._links: dict[str, list[_TypedLink]] = {name: [] for name in slaves}
        for c in typed:
            self._links[c.dest].append(_TypedLink(c, slaves[c.dest]))
        self.terminated: tuple[Slave, float] | None = None

    # --- exchange ----------------------------------------------------------------------------
    def _status(self, slave: Slave, function: str, status: int, time: float):
        if status == 1:
            self.warnings.append(slave.warned(function, time))
            return None
        return (slave, function, status)

    def read_outputs(self, time: float, names=None):
        """Read the outputs of ``names`` (default all) into ``Y`` and the typed values."""
        for name in (self.order if names is None else names):
            spec = self._out.get(name)
            if spec is not None:
                fn, args, slave = spec
                st = fn(*args)
                if st:
                    fail = self._status(slave, slave.GET_FLOAT, st, time)
                    if fail:
                        return fail
            typed = self.typed_outputs.get(name)
            if typed:
                values = self._typed_readers[name](time)
                for var, value in zip(typed, values):
                    self.typed_values[(name, var)] = value
        return None

    def set_inputs(self, name: str, time: float, h: float = 0.0):
        """Set the inputs of one component from ``Y`` and the typed values."""
        spec = self._in.get(name)
        if spec is not None:
            spec.gather(self.Y, h)
            fn, args = spec.call
            st = fn(*args)
            if st:
                fail = self._status(spec.slave, spec.slave.SET_FLOAT, st, time)
                if fail:
                    return fail
        for link in self._links[name]:
            value = self.typed_values[link.key]
            if value is None:  # an output without a start value, not yet read
                continue
            if link.convert is not None:
                try:
                    value = link.convert(value)
                except ValueError as exc:
                    raise RunStopped(f"stopped at t = {time:.9g} s: {exc}", time) from None
            link.dest.set_value(link.name, value, time=time)
        return None

    def propagate_initial(self, time: float, passes: int):
        """Initialization mode: read every output, then ``passes`` rounds of (set inputs,
        read outputs) in order."""
        fail = self.read_outputs(time)
        if fail:
            return fail
        for _ in range(passes):
            for name in self.order:
                fail = self.set_inputs(name, time) or self.read_outputs(time, (name,))
                if fail:
                    return fail
        return None

    def _stepped(self, slave: Slave, st: int, t: float):
        if st == TERMINATED:
            if self.terminated is None:
                end = slave.end_time if slave.end_time is not None else t
                self.terminated = (slave, end)
            return None
        return self._status(slave, slave.DO_STEP, st, t)

    # --- one communication step ------------------------------------------------------------------
    def jacobi_stepper(self):
        """``step(t, h)``: Jacobi step [t, t + h] (all inputs from the outputs at t, then all
        FMUs step, then all outputs are read). A closure over prebound calls: the master's
        inner loop."""
        Y = self.Y
        gathers = [spec for spec in self._in.values() if not spec.direct]
        sets = [spec.call + (spec.slave,) for spec in self._in.values()]
        links = any(self._links.values())
        steps = [(self.slaves[n].stepper(self.no_set_prior), self.slaves[n])
                 for n in self.order]
        gets = list(self._out.values())
        typed = bool(self.typed_outputs)
        stepped, status = self._stepped, self._status
        set_inputs, read_outputs = self.set_inputs, self.read_outputs

        def step(t: float, h: float):
            if links:
                for name in self.order:
                    fail = set_inputs(name, t)
                    if fail:
                        return fail
            else:
                for spec in gathers:
                    spec.gather(Y)
                for fn, args, slave in sets:
                    st = fn(*args)
                    if st and status(slave, slave.SET_FLOAT, st, t):
                        return (slave, slave.SET_FLOAT, st)
            for do, slave in steps:
                st = do(t, h)
                if st and stepped(slave, st, t):
                    return (slave, slave.DO_STEP, st)
            if typed:
                return read_outputs(t + h)
            for fn, args, slave in gets:
                st = fn(*args)
                if st and status(slave, slave.GET_FLOAT, st, t + h):
                    return (slave, slave.GET_FLOAT, st)
            return None

        return step

    def gauss_seidel_stepper(self):
        """``step(t, h)``: Gauss-Seidel step [t, t + h] in :attr:`order` (Taylor chains of
        inputs whose sources stepped first re-expanded about t)."""
        rank = {n: i for i, n in enumerate(self.order)}
        for name, spec in self._in.items():
            if spec.chains and all(rank[s] < rank[name] for s in spec.sources):
                spec.use_shift()
        plan = [(name, self.slaves[name], self.slaves[name].stepper(self.no_set_prior))
                for name in self.order]
        set_inputs, read_outputs, stepped = self.set_inputs, self.read_outputs, self._stepped

        def step(t: float, h: float):
            for name, slave, do in plan:
                fail = set_inputs(name, t, h)
                if fail:
                    return fail
                st = do(t, h)
                if st and stepped(slave, st, t):
                    return (slave, slave.DO_STEP, st)
                fail = read_outputs(t + h, (name,))
                if fail:
                    return fail
            return None

        return step

    # --- FMU state ---------------------------------------------------------------------------------
    def save(self, time: float) -> tuple[list, np.ndarray, dict]:
        """States of every FMU and copies of ``Y`` and the typed values (free with
        :meth:`discard`)."""
        states = []
        try:
            for name in self.order:
                states.append(self.slaves[name].get_state(time))
        except BaseException:
            self.discard((states, None, None))
            raise
        return states, self.Y.copy(), dict(self.typed_values)

    def restore(self, saved, time: float) -> None:
        """Set every FMU back to the saved state; ``Y`` and the typed values too."""
        states, y, typed = saved
        for name, state in zip(self.order, states):
            self.slaves[name].set_state(state, time)
        self.Y[:] = y
        self.typed_values.update(typed)
        self.terminated = None  # a termination in the steps undone is undone too

    def discard(self, saved) -> None:
        """Free saved states."""
        states = saved[0]
        for name, state in zip(self.order, states):
            if self.slaves[name].state != "fatal":  # a fatal FMU takes no more calls
                self.slaves[name].free_state(state)
        states.clear()
