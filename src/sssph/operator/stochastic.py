r"""The stochastic model of a run: its germs, its random inputs and how each couples.

The germs are one list (docs/theory.md, "Uncertain inputs"): the M KL variables of the
conductivity field first (standard normal), then one germ per random scalar input, in
the order of :meth:`sssph.config.Case.input_specs`. Each input is a
:class:`ScalarInput`: its typed spec (:class:`~sssph.inputs.InputSpec`: key, kind, wall),
its law (:class:`~sssph.uq.variables.RandomScalar`) and its germ. How it enters the
Galerkin system follows from its kind alone:

* the conductivity field: the coupling :math:`c_{k\alpha\beta} = E[\xi_k \Psi_\alpha
  \Psi_\beta]` with the terms κ = [k̄, √λ_m φ_m] (Gaussian), or
  :math:`E[\Psi_\gamma \Psi_\alpha \Psi_\beta]` with the chaos terms of a lognormal
  field to degree 2p;
* a source input (a wall temperature, a heat flux, an ambient temperature, the heat
  source): the chaos coefficients of its fluctuation X − μ (:meth:`source_modes`); a
  film coefficient h: the sub-inputs of its lever's expansion
  :math:`\sum_n c_n \psi_n(\xi_h)`, each with the modes of ψ_n T∞ and the mode coupling
  :math:`E[\psi_n \Psi_\alpha \Psi_\beta]` of its matrix (:meth:`source_couplings`);
* the density and the specific heat: the Galerkin mass E[ρc Ψ_α Ψ_β] and its change of
  variables (:meth:`heat_capacity_transform`);
* the initial temperature: the initial modes (:meth:`initial_modes`).

For the sampling methods the same model gives each input's value at germ points
(:meth:`sample_source_modes`, :meth:`sample_couplings`, :meth:`sample_heat_capacity`,
:meth:`sample_initial`).

Examples
--------
>>> from sssph.inputs import InputKind, InputSpec
>>> from sssph.uq.chaos.basis import ChaosBasis
>>> spec = InputSpec("boundary.left.temperature", InputKind.WALL_TEMPERATURE, "left",
...                  100.0, 5.0, "gaussian")
>>> model = StochasticModel.of((spec,), n_kl=0)
>>> basis = ChaosBasis.create(model.dim, 2, model.families)
>>> model.source_modes(basis).tolist()      # 5 ξ: the first-order mode
[[0.0, 5.0, 0.0]]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from sssph.errors import CaseError
from sssph.inputs import InputKind, InputSpec
from sssph.operator.coupling import ModeCoupling
from sssph.uq.variables import (FILM_TERMS, RandomScalar, RandomVariable, germ_polynomials,
                                product_modes, univariate_modes)

__all__ = ["ScalarInput", "StochasticModel"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ScalarInput:
    """One random scalar input: its spec, its law and its germ (the index among the
    run's germs, after the M KL ones)."""

    spec: InputSpec
    law: RandomScalar
    germ: int

    @property
    def key(self) -> str:
        """Its case key."""
        return self.spec.key

    @property
    def kind(self) -> InputKind:
        """What it is."""
        return self.spec.kind


@dataclass(frozen=True)
class StochasticModel:
    """The germs and random inputs of a run (module docstring).

    Attributes
    ----------
    n_kl : int
        M, the KL variables of the conductivity field (0: a deterministic field).
    lognormal : bool
        The field is lognormal (its terms are chaos terms of k, not KL terms).
    log_mean : float
        μ_g of ln k for a lognormal field [ln(W/(m K))], else 0.
    inputs : tuple of ScalarInput
        The random scalars, germs M, M+1, ….
    density, specific_heat : float
        The means of ρ [kg/m³] and c [J/(kg K)].
    ambient : mapping
        The mean ambient temperature [°C] of each convection wall (a film coefficient's
        source h T∞ where T∞ is not random).
    initial : float
        The mean initial temperature [°C].
    """

    n_kl: int = 0
    lognormal: bool = False
    log_mean: float = 0.0
    inputs: tuple[ScalarInput, ...] = ()
    density: float = 0.0
    specific_heat: float = 0.0
    ambient: Mapping[str, float] = field(default_factory=dict)
    initial: float = 0.0

    @classmethod
    def of(cls, specs: tuple[InputSpec, ...], n_kl: int, *, lognormal: bool = False,
           log_mean: float = 0.0, density: float = 0.0, specific_heat: float = 0.0,
           ambient: Mapping[str, float] | None = None, initial: float = 0.0
           ) -> "StochasticModel":
        """The model of M = ``n_kl`` KL variables and the random scalars ``specs`` (germs
        M, M+1, … in that order)."""
        inputs = tuple(ScalarInput(s, RandomScalar(s.key, s.mean, s.std, s.distribution),
                                   n_kl + j) for j, s in enumerate(specs))
        return cls(int(n_kl), bool(lognormal), float(log_mean), inputs, float(density),
                   float(specific_heat), dict(ambient or {}), float(initial))

    # ------------------------------------------------------------------ the germs
    @property
    def dim(self) -> int:
        """The number of germs, M + the random scalars."""
        return self.n_kl + len(self.inputs)

    @property
    def families(self) -> tuple[str, ...]:
        """The polynomial family of each germ (Hermite for the KL variables)."""
        return ("hermite",) * self.n_kl + tuple(i.law.family for i in self.inputs)

    def variables(self, field_distribution: str = "gaussian") -> tuple[RandomVariable, ...]:
        """Every germ as results.nc names it: ``kl1``… (group ``conductivity``), then
        the random scalars (each its own group)."""
        kl = tuple(RandomVariable(f"kl{m + 1}", field_distribution, "hermite",
                                  "conductivity") for m in range(self.n_kl))
        return kl + tuple(i.law.variable for i in self.inputs)

    @property
    def sources(self) -> tuple[ScalarInput, ...]:
        """The inputs that enter the right-hand side (in germ order)."""
        return tuple(i for i in self.inputs if i.kind.is_source)

    @property
    def source_rows(self) -> tuple[ScalarInput, ...]:
        """The input of each row of :meth:`source_modes` (a film coefficient once for
        each of its :data:`~sssph.uq.variables.FILM_TERMS` sub-inputs)."""
        return tuple(i for i in self.sources
                     for _ in range(FILM_TERMS if i.kind is InputKind.FILM_COEFFICIENT
                                    else 1))

    @property
    def source_keys(self) -> tuple[str, ...]:
        """The key of each row of :meth:`source_modes`."""
        return tuple(i.key for i in self.source_rows)

    def find(self, kind: InputKind, wall: str | None = None) -> ScalarInput | None:
        """The input of ``kind`` (on ``wall``), or None."""
        return next((i for i in self.inputs if i.kind is kind and i.spec.wall == wall),
                    None)

    def _ambient_of(self, film: ScalarInput) -> ScalarInput | None:
        return self.find(InputKind.AMBIENT_TEMPERATURE, film.spec.wall)

    # ------------------------------------------------------------------ Galerkin
    def source_modes(self, basis: Any) -> FloatArray | None:
        r"""(R, P) chaos coefficients of the source inputs in ``basis``: of each one's
        fluctuation X_r − μ_r, and for a film coefficient's sub-inputs n of ψ_n(ξ_h) T∞
        (T∞'s own expansion when it is random, else its mean); None without sources."""
        rows = []
        for s in self.sources:
            if s.kind is not InputKind.FILM_COEFFICIENT:
                c = s.law.coefficients(basis.order)
                c[0] = 0.0
                rows.append(univariate_modes(basis.multi_indices, s.germ, c))
                continue
            t_inf = self._ambient_of(s)
            factor = ([(t_inf.germ, t_inf.law.coefficients(basis.order))]
                      if t_inf is not None else [])
            scale = 1.0 if factor else float(self.ambient.get(s.spec.wall or "", 0.0))
            for n in range(FILM_TERMS):
                e = np.zeros(n + 1)
                e[n] = 1.0
                rows.append(scale * product_modes(basis.multi_indices, [(s.germ, e), *factor]))
        return np.array(rows) if rows else None

    def source_couplings(self, basis: Any) -> FloatArray | None:
        r"""(R, P, P) mode couplings of the source inputs' matrices: for a film
        coefficient's sub-input n, :math:`E[\psi_n(\xi_h) \Psi_\alpha \Psi_\beta]` (zero
        for n > 2p), zeros for the other inputs; None without a random film
        coefficient."""
        from sssph.uq.chaos.basis import ChaosBasis
        from sssph.uq.chaos.tensors import triple_tensor

        if self.find_kind(InputKind.FILM_COEFFICIENT) is None:
            return None
        blocks = []
        for s in self.sources:
            if s.kind is not InputKind.FILM_COEFFICIENT:
                blocks.append(np.zeros((1, basis.size, basis.size)))
                continue
            gamma = np.zeros((FILM_TERMS, basis.dim), np.int64)
            gamma[:, s.germ] = np.arange(FILM_TERMS)
            blocks.append(triple_tensor(basis, ChaosBasis.of(gamma, basis.families)).to_dense())
        return np.concatenate(blocks)

    def find_kind(self, kind: InputKind) -> ScalarInput | None:
        """The first input of ``kind`` on any wall, or None."""
        return next((i for i in self.inputs if i.kind is kind), None)

    def heat_capacity_transform(self, basis: Any) -> tuple[FloatArray, float] | None:
        r"""The change of chaos variables of a random heat capacity ρc(ξ) = ρ(ξ_a) c(ξ_b).

        The Galerkin mass is :math:`V_i B` with :math:`B_{\alpha\beta} = E[\rho c\,
        \Psi_\alpha \Psi_\beta]` (exact from the inputs' chaos to order 2p: the same at
        every particle). With :math:`W = \overline{\rho c}\, D`, D = diag E[Ψ²],
        :math:`K = W^{-1/2} B W^{-1/2}` and :math:`Q = W^{-1/2} K^{-1/2} W^{1/2}`,
        :math:`Q^T B Q = W`: the state U of T = U Qᵀ obeys the Galerkin equations with
        the coupling :math:`Q^T C_k Q`, the sources S Q and the diagonal mass W, so every
        integrator and solver carries over, symmetric where they were (Q → I as the
        spread vanishes). Returns (Q, smallest eigenvalue of K) or None without a
        random ρ or c.

        Raises
        ------
        CaseError
            When B is not positive definite (a Gaussian ρ or c too wide for the order).
        """
        from sssph.uq.chaos.basis import ChaosBasis
        from sssph.uq.chaos.tensors import triple_tensor

        parts = []
        for kind, mean in ((InputKind.DENSITY, self.density),
                           (InputKind.SPECIFIC_HEAT, self.specific_heat)):
            inp = self.find(kind)
            parts.append((inp.germ, inp.law.coefficients(2 * basis.order)) if inp is not None
                         else (-1, np.array([mean])))
        if parts[0][0] < 0 and parts[1][0] < 0:
            return None
        rows, vals = [], []
        for n, x in enumerate(parts[0][1]):
            for m, y in enumerate(parts[1][1]):
                if x * y == 0.0 or n + m > 2 * basis.order:
                    continue
                g = np.zeros(basis.dim, np.int64)
                if parts[0][0] >= 0:
                    g[parts[0][0]] += n
                if parts[1][0] >= 0:
                    g[parts[1][0]] += m
                rows.append(g)
                vals.append(x * y)
        t = triple_tensor(basis, ChaosBasis.of(np.array(rows), basis.families)).to_dense()
        B = np.einsum("g,gab->ab", np.array(vals), t)
        w = parts[0][1][0] * parts[1][1][0] * np.asarray(basis.norms)      # W = E[ρc] D
        K = B / np.sqrt(np.outer(w, w))
        lam, V = np.linalg.eigh(0.5 * (K + K.T))
        if lam.min() <= 0.0:
            key = "material.density" if parts[0][0] >= 0 else "material.specific_heat"
            raise CaseError(key, f"the Galerkin heat capacity is not positive definite at "
                            f"this std and chaos order (smallest relative eigenvalue "
                            f"{lam.min():.3g}); lower the std, lower chaos.order, or use "
                            f"distribution = \"lognormal\"")
        k_inv_half = (V / np.sqrt(lam)) @ V.T
        Q = (k_inv_half * np.sqrt(w)[None, :]) / np.sqrt(w)[:, None]
        return Q, float(lam.min())

    def conductivity_coupling(self, basis: Any, kl_terms: FloatArray | None,
                              kbar: FloatArray) -> tuple[ModeCoupling, FloatArray]:
        r"""The conductivity's coupling and the terms κ (N, K) it multiplies: for a
        Gaussian field :math:`E[\xi_k \Psi_\alpha \Psi_\beta]` with κ = [k̄, √λ_m φ_m]
        (c_0 = diag E[Ψ²] alone for a deterministic one), for a lognormal field
        :math:`E[\Psi_\gamma \Psi_\alpha \Psi_\beta]` with its chaos terms to degree 2p
        (:mod:`sssph.uq.randomfield.lognormal`: exact Galerkin matrices E[k Ψ_α Ψ_β])."""
        from sssph.uq.chaos.basis import ChaosBasis, total_degree_indices
        from sssph.uq.chaos.bounds import galerkin_radius
        from sssph.uq.chaos.tensors import linear_tensor, triple_tensor
        from sssph.uq.randomfield.lognormal import lognormal_terms

        if kl_terms is not None and self.lognormal:
            M = kl_terms.shape[1]
            gamma = total_degree_indices(M, 2 * basis.order)
            padded = np.zeros((gamma.shape[0], basis.dim), np.int64)
            padded[:, :M] = gamma
            tensor = triple_tensor(basis, ChaosBasis.of(padded, basis.families))
            kappa = np.ascontiguousarray(lognormal_terms(kl_terms, self.log_mean, gamma))
            return ModeCoupling.from_tensor(tensor, basis.norms, 0.0, expansion=True), kappa
        # an index set inside the total-degree set of order p: the same (conservative)
        # radius
        coupling = ModeCoupling.from_tensor(linear_tensor(basis, self.n_kl), basis.norms,
                                            galerkin_radius(basis.order) if self.n_kl else 0.0)
        kappa = (np.column_stack([kbar, kl_terms]) if kl_terms is not None
                 else kbar[:, None])
        return coupling, kappa

    def coupling(self, basis: Any, kl_terms: FloatArray | None,
                 kbar: FloatArray) -> tuple[ModeCoupling, FloatArray]:
        """The whole Galerkin coupling of ``basis`` and the conductivity terms κ:
        :meth:`conductivity_coupling`, the source inputs' modes and couplings, and a
        random heat capacity's change of variables, all projected on ``basis`` (for a
        run, or for the truncation estimate's order-(p+1) system).

        Raises
        ------
        CaseError
            When a random heat capacity's Galerkin mass is not positive definite.
        """
        coupling, kappa = self.conductivity_coupling(basis, kl_terms, kbar)
        coupling = coupling.with_inputs(self.source_modes(basis),
                                        self.source_couplings(basis))
        transform = self.heat_capacity_transform(basis)
        if transform is not None:
            coupling = coupling.transformed(transform[0])
        return coupling, kappa

    def initial_modes(self, basis: Any) -> FloatArray:
        """(P,) chaos coefficients of the initial temperature (its expansion when it is
        random, else its mean in mode 0)."""
        out = np.zeros(basis.size)
        inp = self.find(InputKind.INITIAL_TEMPERATURE)
        if inp is None:
            out[0] = self.initial
            return out
        return univariate_modes(basis.multi_indices, inp.germ,
                                inp.law.coefficients(basis.order))

    # ------------------------------------------------------------------ samples
    def sample_source_modes(self, xi: FloatArray) -> FloatArray | None:
        """(R, S) the source inputs at the samples, as a batch's input modes: each one's
        X_r(ξ_s) − μ_r, a film coefficient's sub-inputs ψ_n(ξ_h,s) T∞(ξ_s); ``xi``
        (S, len(inputs)) the scalars' germs. None without sources."""
        xi = np.atleast_2d(np.asarray(xi, np.float64))
        rows: list[Any] = []
        for s in self.sources:
            j = s.germ - self.n_kl
            if s.kind is InputKind.FILM_COEFFICIENT:
                t_inf_in = self._ambient_of(s)
                t_inf = (t_inf_in.law.value(xi[:, t_inf_in.germ - self.n_kl])
                         if t_inf_in is not None
                         else float(self.ambient.get(s.spec.wall or "", 0.0)))
                psi = germ_polynomials(s.law.family, xi[:, j], FILM_TERMS - 1)     # (S, n)
                rows.extend(psi.T * t_inf)
            else:
                rows.append(np.asarray(s.law.value(xi[:, j]), np.float64) - s.law.mean)
        return np.array(rows) if rows else None

    def sample_initial(self, xi: FloatArray) -> FloatArray | None:
        """The initial temperature at the samples (S,), None when it is not random."""
        inp = self.find(InputKind.INITIAL_TEMPERATURE)
        if inp is None:
            return None
        xi = np.atleast_2d(np.asarray(xi, np.float64))
        return np.asarray(inp.law.value(xi[:, inp.germ - self.n_kl]), np.float64)

    def sample_couplings(self, xi: FloatArray) -> FloatArray | None:
        """(R, S, S) mode couplings of the source inputs' matrices at the samples: for a
        film coefficient's sub-input n, diag(ψ_n(ξ_s)), zeros for the other inputs; None
        without a random film coefficient."""
        xi = np.atleast_2d(np.asarray(xi, np.float64))
        if self.find_kind(InputKind.FILM_COEFFICIENT) is None:
            return None
        S = xi.shape[0]
        blocks = []
        for s in self.sources:
            if s.kind is not InputKind.FILM_COEFFICIENT:
                blocks.append(np.zeros((1, S, S)))
                continue
            psi = germ_polynomials(s.law.family, xi[:, s.germ - self.n_kl],
                                   FILM_TERMS - 1)                                # (S, n)
            blocks.append(np.einsum("sn,st->nst", psi, np.eye(S)))
        return np.concatenate(blocks)

    def sample_heat_capacity(self, xi: FloatArray) -> FloatArray | None:
        """ρc(ξ_s)/ρc̄ (S,) of the samples' random density and specific heat, None when
        neither is random."""
        xi = np.atleast_2d(np.asarray(xi, np.float64))
        ratio = np.ones(xi.shape[0])
        found = False
        for s in self.inputs:
            if s.kind.is_heat_capacity:
                ratio = ratio * np.asarray(s.law.value(xi[:, s.germ - self.n_kl]),
                                           np.float64) / s.law.mean
                found = True
        return ratio if found else None
