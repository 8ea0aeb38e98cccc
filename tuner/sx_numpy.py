"""Evaluate a CasADi SX Function on NumPy batches, one NumPy operation per SX instruction.

CasADi's own numeric evaluation handles one point per call (``Function.map`` loops
over the points in C, about 8 us per point for a plant's equations of motion);
replaying the Function's instruction list on whole arrays instead costs one
vectorised NumPy operation per instruction for the whole batch. The SX Function
keeps its common subexpressions, so nothing is recomputed.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable, Sequence

import numpy as np

__all__ = ["batched"]


def _operations() -> dict[int, Callable[..., Any]]:
    import casadi as ca

    return {
        ca.OP_ASSIGN: lambda a: a, ca.OP_ADD: np.add, ca.OP_SUB: np.subtract,
        ca.OP_MUL: np.multiply, ca.OP_DIV: np.divide, ca.OP_NEG: np.negative,
        ca.OP_SQ: np.square, ca.OP_TWICE: lambda a: 2.0 * a, ca.OP_INV: np.reciprocal,
        ca.OP_SIN: np.sin, ca.OP_COS: np.cos, ca.OP_TAN: np.tan, ca.OP_TANH: np.tanh,
        ca.OP_EXP: np.exp, ca.OP_LOG: np.log, ca.OP_SQRT: np.sqrt, ca.OP_FABS: np.abs,
        ca.OP_POW: np.power, ca.OP_CONSTPOW: np.power, ca.OP_ATAN2: np.arctan2,
        ca.OP_FMIN: np.minimum, ca.OP_FMAX: np.maximum, ca.OP_SIGN: np.sign,
        ca.OP_LT: np.less, ca.OP_LE: np.less_equal, ca.OP_EQ: np.equal,
        ca.OP_NE: np.not_equal, ca.OP_NOT: np.logical_not, ca.OP_AND: np.logical_and,
        ca.OP_OR: np.logical_or,
        ca.OP_IF_ELSE_ZERO: lambda c, a: np.where(c, a, 0.0),
    }


@lru_cache(maxsize=None)
def batched(function: Any) -> Callable[[Sequence[Any]], list[np.ndarray]]:
    """A NumPy evaluator of an SX Function whose inputs are dense column vectors.

    Parameters
    ----------
    function : casadi.Function
        An SX Function (``Function`` of ``SX`` expressions).

    Returns
    -------
    callable
        ``evaluate(inputs) -> outputs``. Input i is an array ``(..., n_i)`` (the
        leading axes are the batch; a 1-D array is one point). Output j is
        ``(batch..., rows)`` for a column-vector output, else ``(batch..., rows,
        columns)``; structural zeros are 0.
    """
    import casadi as ca

    operations = _operations()
    unary = {ca.OP_ASSIGN, ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_INV, ca.OP_SIN, ca.OP_COS,
             ca.OP_TAN, ca.OP_TANH, ca.OP_EXP, ca.OP_LOG, ca.OP_SQRT, ca.OP_FABS, ca.OP_SIGN,
             ca.OP_NOT}
    program = []  # (tag, target, a, b): 0 unary op a, 1 binary op, 2 input, 3 constant
    outputs_from = []  # (register, output, nonzero)
    for k in range(function.n_instructions()):
        op = function.instruction_id(k)
        args, outs = function.instruction_input(k), function.instruction_output(k)
        if op == ca.OP_INPUT:
            program.append((2, outs[0], args[0], args[1]))
        elif op == ca.OP_OUTPUT:
            program.append((4, args[0], outs[0], outs[1]))
        elif op == ca.OP_CONST:
            program.append((3, outs[0], function.instruction_constant(k), None))
        elif op in operations:
            program.append((0 if op in unary else 1, outs[0], operations[op], tuple(args)))
        else:
            raise NotImplementedError(f"{function.name()}: SX operation {op} has no NumPy "
                                      "counterpart here")
    shapes = [function.size_out(j) for j in range(function.n_out())]
    positions = [np.unravel_index(function.sparsity_out(j).find(), shapes[j], order="F")
                 for j in range(function.n_out())]
    n_work = function.sz_w()

    def evaluate(inputs: Sequence[Any]) -> list[np.ndarray]:
        arrays = [np.asarray(a, dtype=float) for a in inputs]
        batch = np.broadcast_shapes(*(a.shape[:-1] for a in arrays))
        work: list[Any] = [0.0] * n_work
        outputs = [np.zeros(batch + shape) for shape in shapes]
        for tag, target, a, b in program:
            if tag == 1:
                work[target] = a(work[b[0]], work[b[1]])
            elif tag == 0:
                work[target] = a(work[b[0]])
            elif tag == 2:
                work[target] = arrays[a][..., b]
            elif tag == 3:
                work[target] = a
            else:
                rows, columns = positions[a][0][b], positions[a][1][b]
                outputs[a][..., rows, columns] = work[target]
        return [out[..., 0] if shape[1] == 1 else out for out, shape in zip(outputs, shapes)]

    return evaluate
