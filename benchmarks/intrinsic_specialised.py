"""The intrinsic lattice kernel with the coupling compiled in: the kernel that the
plain-loop rendering of :mod:`sssph.operator.backends.plain` replaced in production
(benchmarks/README.md, "Intrinsics or plain loops"), kept here as the other side of
``bench_intrinsics.py``.

:func:`render_specialised` renders the intrinsic template
(:func:`sssph.operator.backends.generated.render_lattice_kernel`) with the contractions
of :func:`specialised_contractions`: for eight sites, the P inputs and outputs held in
registers as vectors.
"""

from __future__ import annotations

from sssph.operator.backends.generated import PARTS, render_lattice_kernel
from sssph.operator.coupling import CouplingEntries

__all__ = ["specialised_contractions", "render_specialised"]


def specialised_contractions(entries: CouplingEntries, K: int, P: int) -> str:
    """The two contractions with the coupling compiled in: for eight sites, the P inputs
    and outputs are vectors held in registers (``y8``, ``o8``); same signatures as the
    generic ones (the entry arrays are then unused)."""
    ek, ea, eb, ev = (a.tolist() for a in entries)
    L = ['@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)',
         "def y8(kt, Tt, Yt, PS, ch):  # pragma: no cover - compiled"]
    L += [f"    k{k} = vload(kt, U({k}) * PS + ch)" for k in range(K)]
    L += [f"    t{a} = vload(Tt, U({a}) * PS + ch)" for a in range(P)]
    seen: set[int] = set()
    for k, a, b, v in zip(ek, ea, eb, ev):
        if b in seen:
            L.append(f"    y{b} = vfmav(y{b}, vscale({v!r}, k{k}), t{a})")
        else:
            L.append(f"    y{b} = vmul(vscale({v!r}, k{k}), t{a})")
            seen.add(b)
    L += [f"    vstore(Yt, U({b}) * PS + ch, y{b})" for b in range(P)]
    L += ["", "", '@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)',
          "def o8(kt, At, Tt, Ot, PS, K, ch):  # pragma: no cover - compiled"]
    L += [f"    o{b} = vload(Ot, U({b}) * PS + ch)" for b in range(P)]
    groups: dict[int, dict[int, list[tuple[int, float]]]] = {}
    for k, a, b, v in zip(ek, ea, eb, ev):
        if v != 0.0:
            groups.setdefault(k, {}).setdefault(a, []).append((b, v))
    for k in sorted(groups):
        L.append(f"    kk = vload(kt, U({k}) * PS + ch)")
        L.append(f"    dd = vload(kt, (K + U({k})) * PS + ch)")
        for a, outs in groups[k].items():
            L.append(f"    u = vfmav(vmul(kk, vload(At, U({a}) * PS + ch)), dd, "
                     f"vload(Tt, U({a}) * PS + ch))")
            L += [f"    o{b} = vfma(o{b}, {v!r}, u)" for b, v in outs]
    L += [f"    vstore(Ot, U({b}) * PS + ch, o{b})" for b in range(P)]
    L += ["", "", '@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)',
          "def contract_y(kt, Tt, Yt, PS, n32, es, ek, ea, ev, P):  # pragma: no cover",
          "    for ch in range(U(0), n32, U(LANES)):",
          "        y8(kt, Tt, Yt, PS, ch)", "", "",
          '@numba.njit(inline="always", boundscheck=False, fastmath=FASTMATH)',
          "def contract_o(kt, At, Tt, Ot, PS, K, nxl, ty, nvx, es, ek, ea, ev, P):"
          "  # pragma: no cover",
          "    for ly in range(U(HALO), U(HALO) + ty):",
          "        for m in range(U(0), nvx):",
          "            o8(kt, At, Tt, Ot, PS, K, ly * nxl + U(LANES) + m * U(LANES))", ""]
    return "\n".join(L) + "\n"


def render_specialised(entries: CouplingEntries, K: int, P: int,
                       parts: tuple[str, ...] = PARTS) -> str:
    """Source of the intrinsic lattice kernel module with ``entries`` (K conductivity
    terms, P modes) compiled in, with ``parts`` of the kernel."""
    what = f"coupling compiled in: K = {K}, P = {P}, {entries.value.size} entries"
    return render_lattice_kernel(parts, specialised_contractions(entries, K, P), what)
