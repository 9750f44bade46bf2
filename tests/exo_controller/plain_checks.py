"""The allocator's result checks in plain Python floats, as `TensionSolver` made them before
they were compiled (`tension._clip_fit`, `nearest_active_set._fit`): the oracle of the
kernels' bits."""
from operator import mul, sub


def residual_margin(lo: list, hi: list, rows: list, tau_list: list, t: list) -> tuple:
    """max |A T - tau| [N m] and the margin [N] of tensions T within the bounds."""
    margin = min(min(map(sub, t, lo)), min(map(sub, hi, t)))
    return max([abs(sum(map(mul, row, t)) - b) for row, b in zip(rows, tau_list)]), margin


def clip_and_check(lo: list, hi: list, rows: list, tau_list: list, tensions: list) -> tuple:
    """Tensions clipped to the bounds, max |A T - tau| and the margin."""
    t = [low if x < low else high if x > high else x for x, low, high in zip(tensions, lo, hi)]
    return (t, *residual_margin(lo, hi, rows, tau_list, t))
