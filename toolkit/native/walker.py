"""One walk over a CasADi SX Function's instruction list, as typed operations.

A ``casadi.Function`` of SX type is a straight-line program over work
variables ``w[0..sz_w)`` (``Function.n_instructions``,
``instruction_id/input/output/constant``). This module reads it once and
yields typed operations; the four evaluators of the model ``M(θ)`` are
emitters over this one walk:

* the C emitter of the compiled backend (:func:`toolkit.native.codegen.emit_c_model`),
* the batched numpy model (:func:`toolkit.native.evaluate.numpy_model`),
* the affine-arithmetic evaluator (:class:`toolkit.native.affine.AffineFunction`),
* the second-order Taylor-model evaluator (:class:`toolkit.native.taylor.TaylorFunction`).

Each emitter supports its own subset of operations and reports the others
with its own error.

Example
-------
>>> import casadi as ca
>>> x = ca.SX.sym("x", 2)
>>> F = ca.Function("f", [x], [ca.sin(x[0]) * x[1]])
>>> [type(op).__name__ for op in walk(F)]
['Input', 'Apply', 'Input', 'Apply', 'Output']
>>> [op.op for op in walk(F) if isinstance(op, Apply)]
['OP_SIN', 'OP_MUL']
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import casadi as ca

from toolkit.errors import CodegenError, InputError

#: CasADi operation codes → names (``ca.OP_ADD`` → ``"OP_ADD"``)
OP_NAMES: dict[int, str] = {getattr(ca, n): n for n in dir(ca) if n.startswith("OP_")}


@dataclass(frozen=True)
class Const:
    """``w[out] = value``."""

    out: int
    value: float


@dataclass(frozen=True)
class Input:
    """``w[out] = input[arg][nz]`` (nonzero ``nz`` of input ``arg``)."""

    out: int
    arg: int
    nz: int


@dataclass(frozen=True)
class Output:
    """``output[res][nz] = w[src]`` (nonzero ``nz`` of output ``res``)."""

    res: int
    nz: int
    src: int


@dataclass(frozen=True)
class Apply:
    """``w[out] = op(w[args[0]], …)``: a unary or binary operation.

    ``op`` is the CasADi name (``"OP_ADD"``, ``"OP_SIN"``, …), ``code`` its
    operation code.
    """

    op: str
    code: int
    out: int
    args: tuple[int, ...]


Op = Const | Input | Output | Apply


def walk(F: ca.Function) -> Iterator[Op]:
    """The instructions of the SX Function ``F``, in order, as typed operations."""
    for i in range(F.n_instructions()):
        code = F.instruction_id(i)
        ins = F.instruction_input(i)
        outs = F.instruction_output(i)
        if code == ca.OP_CONST:
            yield Const(outs[0], float(F.instruction_constant(i)))
        elif code == ca.OP_INPUT:
            yield Input(outs[0], ins[0], ins[1])
        elif code == ca.OP_OUTPUT:
            yield Output(outs[0], outs[1], ins[0])
        else:
            yield Apply(OP_NAMES.get(code, str(code)), code, outs[0], tuple(ins))


def output_positions(F: ca.Function) -> list[list[tuple[int, int]]]:
    """Per output ``k``, the (row, column) of each of its nonzeros, in order."""
    return [list(zip(F.sparsity_out(k).row(), F.sparsity_out(k).get_col())) for k in range(F.n_out())]


class RangeProgram:
    """An SX Function of one vector input as a program for a range arithmetic (affine forms, Taylor models):
    ``f`` (expanded to SX if needed), its operations ``prog`` (:func:`walk`), the input's size ``d``, the work
    vector's ``n_w`` and each output's nonzeros ``out_nnz``.

    Raises
    ------
    InputError
        ``f`` has more than one input.
    CodegenError
        An operation outside ``ops`` (``what`` names the arithmetic in the message).
    """

    def __init__(self, f: ca.Function, ops, what: str):
        if not f.is_a("SXFunction"):
            f = f.expand()
        if f.n_in() != 1:
            raise InputError(f"{what} needs a Function of one vector input")
        self.prog = list(walk(f))
        for op in self.prog:
            if isinstance(op, Apply) and op.op not in ops:
                raise CodegenError(f"{what}: operation {op.op} is not supported")
        self.f = f
        self.d = f.nnz_in(0)
        self.n_w = f.sz_w()
        self.out_nnz = [f.nnz_out(i) for i in range(f.n_out())]
