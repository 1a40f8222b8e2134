"""Configuration: frozen, keyword-only dataclasses with SI defaults.

Every parameter is declared with :func:`param`, which records its unit, a
one-line description and its allowed range in the field metadata. The same
metadata drives validation (``__post_init__`` of :class:`Config`), the
``falling-water params CASE`` listing and the parsing of ``--set NAME=VALUE``.
Configuration files are TOML, read with the standard library; nothing in them
is executed. Unknown names are an error.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Iterable, Mapping

from .errors import UserError


def param(default: Any, unit: str = "", doc: str = "", *, min: float | None = None,
          max: float | None = None, min_exclusive: bool = False,
          choices: Iterable[str] | None = None):
    """Declare a configuration field with its unit, description and range.

    Parameters
    ----------
    default : the SI default.
    unit : unit string shown by ``params`` ("m", "s", "Pa", "" for none).
    doc : one-line description.
    min, max : allowed range (inclusive unless ``min_exclusive``).
    choices : allowed names for a string parameter.
    """
    meta = {"unit": unit, "doc": doc, "min": min, "max": max,
            "min_exclusive": min_exclusive,
            "choices": tuple(choices) if choices is not None else None}
    return dataclasses.field(default=default, metadata=meta)


@dataclass(frozen=True, kw_only=True)
class Config:
    """Base of every configuration: validates ranges and choices on creation."""

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            meta = f.metadata
            if not meta:
                continue
            if meta.get("choices") is not None and value not in meta["choices"]:
                raise UserError(
                    f"Parameter '{f.name}' must be one of {', '.join(meta['choices'])}, "
                    f"not '{value}'.")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            if not math.isfinite(value):
                raise UserError(f"Parameter '{f.name}' must be a finite number, not {value}.")
            lo, hi = meta.get("min"), meta.get("max")
            if lo is not None:
                bad = value <= lo if meta.get("min_exclusive") else value < lo
                if bad:
                    rel = ">" if meta.get("min_exclusive") else ">="
                    raise UserError(f"Parameter '{f.name}' must be {rel} {lo}, not {value}; "
                                    f"set it with --set {f.name}=VALUE.")
            if hi is not None and value > hi:
                raise UserError(f"Parameter '{f.name}' must be <= {hi}, not {value}; "
                                f"set it with --set {f.name}=VALUE.")

    # -- helpers -----------------------------------------------------------
    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _field_type(cls, name: str):
    for f in fields(cls):
        if f.name == name:
            t = f.type if not isinstance(f.type, str) else f.type
            return t, f
    raise KeyError(name)


def _coerce(cls, name: str, raw: Any) -> Any:
    """Turn a raw value (a string from --set, or a TOML value) into the field's type."""
    _, f = _field_type(cls, name)
    default = f.default
    tname = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    kind = type(default) if default is not dataclasses.MISSING and default is not None else None
    if kind is None:
        kind = {"float": float, "int": int, "bool": bool, "str": str}.get(tname.split("|")[0].strip(), str)
    try:
        if kind is bool:
            if isinstance(raw, bool):
                return raw
            s = str(raw).strip().lower()
            if s in ("1", "true", "yes", "on"):
                return True
            if s in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if kind is int:
            if isinstance(raw, bool):
                raise ValueError
            if isinstance(raw, float):
                if not raw.is_integer():
                    raise ValueError
                return int(raw)
            return int(str(raw).strip())
        if kind is float:
            if isinstance(raw, bool):
                raise ValueError
            return float(raw) if not isinstance(raw, str) else float(raw.strip())
        return str(raw)
    except (TypeError, ValueError):
        what = {bool: "true or false", int: "a whole number", float: "a number"}.get(kind, "a value")
        raise UserError(f"Parameter '{name}' must be {what}, not '{raw}'.") from None


def build_config(cls, overrides: Mapping[str, Any] | None = None, *, context: str = "",
                 listing: str = "falling-water params CASE"):
    """Create ``cls`` from raw overrides, rejecting unknown names.

    Parameters
    ----------
    cls : a :class:`Config` subclass.
    overrides : name -> raw value (string or TOML value).
    context : words naming what is configured, for error messages
        (e.g. ``"case 'dam_break'"``).
    listing : the command that lists the valid names, for error messages.
    """
    overrides = dict(overrides or {})
    known = set(cls.names())
    for name in overrides:
        if name not in known:
            hint = f" for {context}" if context else ""
            raise UserError(f"Unknown parameter '{name}'{hint}; "
                            f"list the parameters with `{listing}`.")
    values = {k: _coerce(cls, k, v) for k, v in overrides.items()}
    return cls(**values)


def parse_sets(items: Iterable[str] | None) -> dict[str, str]:
    """Parse ``--set NAME=VALUE`` items into a dict (later items win)."""
    out: dict[str, str] = {}
    for item in items or ():
        if "=" not in item:
            raise UserError(f"'--set {item}' is not of the form NAME=VALUE; "
                            f"write for example --set d=0.01.")
        k, v = item.split("=", 1)
        k = k.strip()
        if not k:
            raise UserError(f"'--set {item}' has no parameter name before '='.")
        out[k] = v.strip()
    return out


def load_toml(path: str | Path | None) -> dict[str, Any]:
    """Read a flat TOML file of parameters (a ``[params]`` table is also accepted).

    Any other table, or an array, is refused: a parameter is one
    ``NAME = VALUE`` line, and a line that TOML puts into a table would
    otherwise be dropped without a word.
    """
    if path is None:
        return {}
    p = Path(path)
    if not p.is_file():
        raise UserError(f"Configuration file '{p}' does not exist; check the path given to --config.")
    try:
        from .io import loads_toml

        data = loads_toml(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise UserError(f"Configuration file '{p}' is not UTF-8 text; save it as UTF-8.") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"Configuration file '{p}' is not valid TOML ({exc}); fix the file.") from None
    except OSError as exc:
        raise UserError(f"Configuration file '{p}' cannot be read ({exc.strerror}); check its permissions.") from None
    if "params" in data and isinstance(data["params"], dict):
        data = {**{k: v for k, v in data.items() if k != "params"}, **data["params"]}
    for k, v in data.items():
        if isinstance(v, dict):
            raise UserError(f"Configuration file '{p}' has a table [{k}]; parameters are plain "
                            f"NAME = VALUE lines at the top of the file (or under [params]).")
        if isinstance(v, list):
            raise UserError(f"Configuration file '{p}' gives '{k}' a list; a parameter takes one value.")
    return dict(data)


def resolve(cls, config_file=None, sets=None, *, context: str = ""):
    """Defaults, then the TOML file, then ``--set`` items: the resolved config."""
    raw = load_toml(config_file)
    raw.update(parse_sets(sets))
    return build_config(cls, raw, context=context)


def describe(cls) -> list[tuple[str, Any, str, str]]:
    """(name, default, unit, doc) of every parameter, for ``params``."""
    rows = []
    for f in fields(cls):
        rows.append((f.name, f.default, f.metadata.get("unit", ""), f.metadata.get("doc", "")))
    return rows


def format_params(cls, title: str = "") -> str:
    rows = describe(cls)
    w = max(len(r[0]) for r in rows)
    wd = max(len(repr(r[1])) for r in rows)
    lines = [title] if title else []
    for name, default, unit, doc in rows:
        lines.append(f"  {name:<{w}}  {default!r:<{wd}}  {unit:<8} {doc}")
    return "\n".join(lines)


def format_toml(cls, title: str = "") -> str:
    """Every parameter of ``cls`` at its default as TOML, each with its unit and
    meaning as a comment (``falling-water params CASE --toml``)."""
    import tomli_w

    lines = [f"# {title}" if title else "", "# Every line is commented out, at its default: uncomment and edit "
             "the ones to change,", "# then pass the file with --config FILE.toml.", ""]
    for name, default, unit, doc in describe(cls):
        value = tomli_w.dumps({name: float(default) if isinstance(default, float) else default}).strip()
        lines.append(f"# {value:<38} # {doc}" + (f" ({unit})" if unit else ""))
    return "\n".join(lines).lstrip("\n") + "\n"


def to_toml(values: Mapping[str, Any]) -> str:
    """Write a flat mapping of scalars as TOML (used for run.toml)."""
    import tomli_w
    return tomli_w.dumps({k: (float(v) if isinstance(v, float) else v) for k, v in values.items()})


@dataclass(frozen=True, kw_only=True)
class SolverConfig(Config):
    """Parameters of the MPS solver shared by every case (SI units).

    Case configurations extend this class with their geometry, so that every
    name is set the same way (``--set NAME=VALUE`` or a TOML file).

    Defaults chosen by validation (``tests/test_mps.py``; a 20 x 20 tank at
    rest for 2 s and dam breaks at a/d = 10 and 20 against Martin and Moyce):

    - ``weight = "wendland"`` (Wendland 1995, finite at r = 0) for every
      solver kernel: with the paper's singular weight ``re/r - 1`` every
      gradient model tried let a tank at rest blow up within 0.5-2 s. The
      classifier keeps the paper's weight (:mod:`sim.classify`).
    - ``gradient = "corrected"`` (renormalised gradient, exact for linear
      fields): the standard form with the minimum-pressure shift
      (Koshizuka and Oka 1996) pumps energy into a tank at rest even with
      the exact hydrostatic pressure imposed; the corrected one leaves the
      lattice tank at rest (KE 5e-10 J/kg) with ``p`` within 0.01 % of
      ``rho g (H - y)``. ``standard`` and ``cmps`` stay available.
    - ``wall_pressure = "mirror"``: walls carry the ghost pressure
      ``p_i + rho g . r_ij`` (a Neumann condition) and, where water is
      thrown at them, their extrapolated pressure; with walls as PPE
      unknowns (``ppe``, the textbook form) the discrete wall rows are not
      consistent with hydrostatics and the tank blew up.
    - ``ppe_source = "mixed"`` (Tanaka and Masunaga 2010): ``standard``
      (density only) blows up with the consistent gradient,
      ``higher_order`` gives 38 % hydrostatic error.
    - Every relaxation is a rate, not a fraction per step, so that at fixed
      physics the result does not depend on the step (the two constraints of
      the pressure equation relaxed as in Baumgarte 1972): ``ppe_tau = 0.1
      s``, the relaxation time of the density error (the density weight of
      the mixed source is ``gamma = h / ppe_tau``, 0.01 at ``h = 1e-3`` s as
      chosen before by the tank at rest, where 0.05 and 0.2 made it
      unstable sooner); ``div_tau = 1e-3`` s, the relaxation time of the
      divergence a step leaves to the next (a step at or above it removes
      that divergence at once, as the projection always did; a shorter step
      removes the share ``dt / div_tau``, and its density target with it);
      ``repulsion_stiffness = 2e5`` 1/s^2, below. ``depth_tau = 12``: the
      density error's relaxation time is at most 12 ``d / sqrt(g (H + 23
      d))`` (``MPSScheme.density_tau``): with ``div_tau`` carrying the
      divergence, a lattice tank at rest moved once it passed 16-17 of these
      times (0.1 s on 20 x 60 particles at d = 1 cm, whose limit is 0.06 s);
      0.7 of it, as for the depth bound of the step. Measured on the forced
      still tank of ``tests/test_turbulence.py`` (d = 2 cm, Tu = 5 %):
      ``std(u) / (Tu U)`` stays at 1.28-1.36 from dt = 1e-3 to 5e-5 s, where
      with the fractions per step it grew from 1.29 to 4.7
      (``benchmarks/bench_dt_convergence.py``, ``docs/solver-convergence.md``):
      the divergence removed whole at every step re-projects each step's
      residual divergence, a velocity kick of a size that does not shrink
      with the step, and with it the density correction's kick.
    - ``collision_dist = 0.8`` (not Koshizuka's 0.5): the consistent
      gradient has no repulsive part, so approaching pairs must be stopped
      earlier; at 0.5 a dam break at Courant 0.3-0.5 blew up, at 0.8 it runs.
    - ``repulsion_dist = 0.9``, ``repulsion_stiffness = 2e5`` 1/s^2: pairs
      closer than 0.9 d are pushed apart by an acceleration of that many
      m/s^2 per metre of deficit (a spring of period 14 ms; at dt = 1e-3 s
      the 0.2 of the deficit per step chosen before); without it water
      entered the floor of a dam break. The collision model is an impulse
      per event (the approach speed of a pair becomes ``-restitution`` times
      itself), so it has no rate to write.
    - ``beta = 0.97``, ``asym = 0.2``, ``beta_min = 0.8``, ``iso_neighbours
      = 1``: a flat surface one particle thick, no interior particle
      flagged (margins measured in ``tests/test_classify.py``).
    - ``re_lap = 2.1`` (the Laplacian on the same 2.1 d as the density):
      the dam-break front at a/d = 10-30 is within 1-2 points of the one
      with ``re_lap = 4.0`` and the tank at rest keeps within 0.05 % of
      ``rho g (H - y)``, at a third of the neighbours, so the step costs
      about half (``benchmarks/bench_mps.py``).
    - ``st_model = "force"``: the surface tension as a body force on the
      surface particles (Nomura et al. 2001, the paper's form).
      ``"pressure"`` makes the Young-Laplace jump ``sigma kappa`` the
      surface particles' Dirichlet pressure instead (the free surface's
      dynamic condition), with the curvature averaged over the surface
      particles within ``st_smooth`` d: a drop at rest keeps still and
      holds ``sigma / R`` inside, where the body force alone is not
      balanced and the drop comes apart (``docs/surface-tension.md``).
    - ``st_curvature = "lens"`` (the counting circle of 4 d) stays the
      default; it sees the far face of a sheet 3 d thick and reads 0.30 / d
      on a flat one. ``fit`` takes the curvature from a parabola fitted to
      the near face's surface particles (:mod:`sim.kernels.surface_tension`:
      0 on that sheet, 1/R within 1 % on drops); it becomes the default once
      the runs it changes (the falling water's references, its discharge,
      pool and breakup tests) have been checked with it.
    - ``preconditioner = "auto"`` (the two-level preconditioner of
      :func:`sim.kernels.ppe.two_level`: Jacobi plus a coarse correction on
      aggregates of 6 d): CG iterations stay at 15-55 whatever the size,
      against ~2 sqrt(N) with Jacobi alone (153 and 298 on 3.4k and 14k
      unknowns of a square at 1e-8); a 17k-particle falling-water step went
      from 40 to 28 ms, and with the solve in numba
      (:func:`sim.kernels.ppe.solve_two_level`) a 13k-unknown solve takes
      5.4 ms against scipy's 13 ms for the same 21 iterations. Classical AMG (``amg``) needs ~5 iterations but its
      set-up and cycles cost more at these sizes; ILU's factorisation costs
      ten times the whole solve.
    - ``ppe_tol = 1e-4`` (relative residual): the same dam-break front and
      tank at rest as 1e-6 with half the Jacobi iterations; 1e-3 moved the
      tip of the falling-water sheet by 3 cm.
    - ``courant = 0.4``: the step of divergence-free SPH (Bender and
      Koschier 2017, ``0.4 d / max|u|``), twice the 0.2 of Koshizuka and
      Oka (1996). The 1 m dam break at d = 0.015 m takes 1,620 steps to 1 s
      instead of 2,493 with the same front (1.3 / 1.1 % from Martin and
      Moyce's two sets after the best shift, at both); at rest and in the
      falling water's quick preset the bound never sets a step
      (``docs/solver-convergence.md``, "The step size").
    - ``depth_tau_step = 0`` (off): above steps of this many ``d / sqrt(g
      (H + 23 d))`` the depth cap of the relaxation time shrinks as ``1 /
      h`` (:meth:`MPSScheme.density_tau`). With 0.16 and the depth bound
      doubled (``depth_courant = 0.32``, ``dt_max = 2e-3``) every tank at
      rest of ``tests/test_tank_at_rest.py`` stays at rest over 3 s and
      the 1 m dam break takes 1,244 steps with its front, but the quick
      dam-break study's coarse front (a/d = 8) moves out of its test
      (``docs/solver-convergence.md``, "The step size").
    - ``depth_courant = 0.16``: a lattice tank at rest moves, and its
      kinetic energy then grows tenfold in 0.2-0.3 s, once ``dt sqrt(g (H +
      23 d)) / d`` passes 0.23 (20 to 80 rows; ``MPSScheme.stable_dt``); 0.7
      of it.
    - ``ppe_alpha = 4.5e-10`` 1/Pa (water, Ikeda et al. 2001): keeps the
      PPE positive definite for a closed region without changing the
      pressure measurably. It acts on the change of the pressure over the
      step (``alpha (p - p^n) / dt^2``, :mod:`sim.kernels.ppe`), which does
      not depend on the step at rest.
    - ``free_surface = "label"``: the pressure's Dirichlet set is the
      surface label (a low density and a one-sided neighbourhood, Gotoh et
      al.'s test), the same set the surface tension and the categories
      use. ``"density"`` takes Koshizuka and Oka's (1996) set for the
      pressure alone, every particle (wall or fluid) with ``n* < beta n0``;
      the labels keep the asymmetry test.
    - ``sps = "with_tu"``: the SPS eddy viscosity acts with the forcing
      (``Tu > 0``); ``"on"`` also at ``Tu = 0``, the eddy viscosity ``nu``
      of the paper's eq. (1) (Gotoh, Shibahara and Sakai 2001), downstream
      of the forcing region's start where the case has one, else on all
      the fluid.
    - ``Tu = 0``: no turbulence model, the laminar scheme. With ``Tu > 0``
      the SPS eddy viscosity (Gotoh, Shibahara and Sakai 2001; Smagorinsky
      constant ``sps_cs``, 0.1 as in large-eddy simulations of shear flows,
      Deardorff 1970) and a synthetic-eddy forcing of intensity ``Tu`` in
      the region that :meth:`turbulence_forcing` names
      (:mod:`sim.kernels.turbulence`); a case without such a region refuses
      ``Tu > 0``.

    References
    ----------
    M. Tanaka and T. Masunaga, Stabilization and smoothing of pressure in MPS
    method by quasi-compressibility, J. Comput. Phys. 229 (2010) 4279-4290.
    J. Baumgarte, Stabilization of constraints and integrals of motion in
    dynamical systems, Comput. Methods Appl. Mech. Eng. 1 (1972) 1-16.
    """

    d: float = param(0.01, "m", "particle diameter (lattice spacing l0)", min=0.0, min_exclusive=True)
    t_end: float = param(1.0, "s", "end time of the run", min=0.0, min_exclusive=True)
    output_dt: float = param(0.05, "s", "interval between snapshots", min=0.0, min_exclusive=True)
    dt_max: float = param(1e-3, "s", "largest time step", min=0.0, min_exclusive=True)
    courant: float = param(0.4, "", "Courant number bounding the time step", min=0.0, min_exclusive=True, max=1.0)
    depth_courant: float = param(0.16, "", "depth bound of the time step, dt sqrt(g (H + 23 d)) / d (0: off)",
                                 min=0.0, max=1.0)
    rho: float = param(998.2, "kg/m^3", "water density", min=0.0, min_exclusive=True)
    nu: float = param(1.004e-6, "m^2/s", "kinematic viscosity of the water", min=0.0)
    g: float = param(9.81, "m/s^2", "gravitational acceleration (pointing -y)", min=0.0, max=1000.0)
    sigma: float = param(0.0, "N/m", "surface tension coefficient (0: not computed)", min=0.0)
    st_curvature: str = param("lens", "", "curvature of the surface tension: the near face's fit (fit) or the "
                              "counting circle (lens, nomura)", choices=("fit", "lens", "nomura"))
    st_model: str = param("force", "", "how the surface tension acts: a body force on the surface particles "
                          "(force, Nomura et al. 2001) or the Young-Laplace pressure sigma kappa as their Dirichlet "
                          "value (pressure)", choices=("force", "pressure"))
    st_smooth: float = param(0.0, "d", "with st_model = pressure: the curvature averaged over the surface "
                             "particles within this radius (0: not)", min=0.0)
    re_n: float = param(2.1, "d", "radius of number density and gradient, in d", min=1.0)
    re_lap: float = param(2.1, "d", "radius of the Laplacian, in d", min=1.0)
    beta: float = param(0.97, "", "free surface when n < beta n0", min=0.0, max=1.0)
    asym: float = param(0.2, "", "surface also needs |sum w r_ij| / (l0 sum w) above this", min=0.0)
    free_surface: str = param("label", "", "the pressure's Dirichlet set: the surface label (label) or every "
                              "particle with n* < beta n0 (density, Koshizuka and Oka 1996)",
                              choices=("label", "density"))
    iso_neighbours: int = param(1, "", "isolated when at most this many fluid neighbours within re_n", min=0)
    ppe_source: str = param("mixed", "", "PPE source term", choices=("standard", "mixed", "higher_order"))
    ppe_tau: float = param(0.1, "s", "relaxation time of the density error in the PPE source (gamma = h / ppe_tau)",
                           min=0.0, min_exclusive=True)
    depth_tau: float = param(12.0, "", "the density error's relaxation time is at most this many d / sqrt(g (H + 23 d)) "
                             "(0: ppe_tau alone)", min=0.0)
    depth_tau_step: float = param(0.0, "", "above steps of this many d / sqrt(g (H + 23 d)), the depth cap of the "
                                  "relaxation time shrinks as 1 / step (0: off; 0.16 keeps the default depth "
                                  "bound's runs)", min=0.0)
    div_tau: float = param(1e-3, "s", "relaxation time of the divergence a step leaves to the next "
                           "(0: removed at every step)", min=0.0)
    gradient: str = param("corrected", "", "pressure gradient model", choices=("standard", "corrected", "cmps"))
    ppe_tol: float = param(1e-4, "", "relative residual of the PPE solve", min=0.0, min_exclusive=True, max=0.1)
    ppe_maxiter: int = param(1000, "", "iteration cap of the PPE solve", min=1)
    preconditioner: str = param("auto", "", "PPE preconditioner (auto: twolevel)",
                                choices=("auto", "twolevel", "none", "jacobi", "ilu", "amg"))
    beta_min: float = param(0.8, "", "surface whatever the asymmetry when n < beta_min n0", min=0.0, max=1.0)
    weight: str = param("wendland", "", "weight function", choices=("standard", "wendland"))
    ppe_alpha: float = param(4.5e-10, "1/Pa", "compressibility in the PPE (Ikeda et al. 2001)", min=0.0)
    wall_pressure: str = param("mirror", "", "wall pressure: hydrostatic ghost (mirror) or PPE unknowns (ppe)",
                               choices=("mirror", "ppe"))
    warm_start: bool = param(True, "", "start CG from the previous pressure")
    clip_negative_pressure: bool = param(True, "", "set negative pressures to 0 after the solve")
    collision: bool = param(True, "", "collision model against clustering (Koshizuka)")
    restitution: float = param(0.2, "", "restitution coefficient of the collision model", min=0.0, max=1.0)
    collision_dist: float = param(0.8, "d", "collision distance, in d", min=0.0, max=1.0)
    repulsion_dist: float = param(0.9, "d", "pairs closer than this are pushed apart (0: off)", min=0.0, max=1.0)
    repulsion_stiffness: float = param(2e5, "1/s^2", "acceleration of the pair repulsion per metre of spacing "
                                       "deficit", min=0.0)
    Tu: float = param(0.0, "", "turbulence intensity u'/U of the approach flow (0: laminar, no turbulence model)",
                      min=0.0, max=0.5)
    sps_cs: float = param(0.1, "", "Smagorinsky constant of the SPS eddy viscosity (acts when Tu > 0, or with sps=on)",
                          min=0.0, max=0.5)
    sps: str = param("with_tu", "", "the SPS eddy viscosity: with the forcing only (with_tu) or also at Tu = 0 (on)",
                     choices=("with_tu", "on"))
    seed: int = param(0, "", "seed of every random choice", min=0)
    threads: int = param(0, "", "kernel threads of the solver (0: all; runs under 1000 particles use 1)", min=0)
    max_particles: int = param(2_000_000, "", "refuse a case that makes more particles than this", min=1)
    max_frames: int = param(100_000, "", "refuse a run that writes more frames than this (t_end / output_dt)",
                            min=1)
    max_steps: int = param(100_000_000, "", "refuse a run that needs more steps than this (at least t_end / dt_max)",
                           min=1)

    def __post_init__(self):
        super().__post_init__()
        if self.Tu > 0 and self.turbulence_forcing() is None:
            raise UserError(f"This case has no approach flow to carry a turbulence intensity (Tu = {self.Tu}); "
                            f"run it with --set Tu=0.")

    def turbulence_forcing(self):
        """The forcing region of a case (:mod:`sim.kernels.turbulence`), or None where it has none.

        Cases with an approach flow return a dict with ``U`` (reference
        velocity, m/s), ``length`` (integral length, m), ``time`` (integral
        time, s), ``x_a``, ``y_b`` (where the region's ramps start, m),
        ``ramp`` (their width, m), ``x_cut`` (downstream end, m),
        ``box`` (xmin, xmax, ymin, ymax the field covers, m) and ``x_sps``
        (the SPS viscosity acts on fluid with ``x > x_sps``).
        """
        return None
