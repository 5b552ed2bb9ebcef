"""What a pour is: the frozen, validated configuration of one DEM deposition.

Units are the granular ones of Silbert et al. (PRE 64, 051302, 2001): sphere diameter
d = 1, mass m = 1 (density 6/pi), gravity g = 1, so time is in sqrt(d/g), forces in m g
and energies in m g d. The contact model is their linear spring-dashpot with
tangential history (LAMMPS ``gran/hooke/history``): k_n = 2 10^5 m g / d,
k_t = 2/7 k_n, gamma_n = 50 sqrt(g/d), gamma_t = gamma_n / 2, Coulomb friction `friction`,
time step 10^-4 sqrt(d/g) (about 50 steps per collision).

Protocols (`PROTOCOLS`), both starting from rest above a rough base:

- ``"rain"``: a dilute cloud (volume fraction 0.1) one diameter above the base falls
  freely; a sphere near the top of an N = 2000 cloud on a 12 x 12 base starts ~75 d up.
- ``"gentle"``: a denser cloud (volume fraction 0.3) just above the base (gap 0.1 d)
  settles through a viscous drag ``-gamma_drag m v`` (``fix viscous``; terminal speed
  g / gamma_drag = 0.25 sqrt(g d)), which removes the impact energy while the contacts
  form; the drag is then switched off and the packing relaxes again to rest.

A pour is at rest when every mobile sphere but at most ``max(1, floor(moving_fraction
n))`` has a kinetic energy (translational + rotational) below `ke_tol` (checked every
1000 steps); it is stopped there, or after `max_time`, and the JSON summary says which
(``at_rest``) and how many spheres still moved (``n_moving``). The few allowed are
rattlers: the spring-dashpot model has no rolling resistance, so a loose sphere rolling
in a pocket of the surface loses almost nothing and can keep the mean kinetic energy
above any threshold indefinitely (a rain pour at friction 1, N = 2000, stalled at
6e-7 m g d per sphere, about one sphere at 0.05 sqrt(g d), while the rest was still).
"""

from __future__ import annotations

import dataclasses
import math

__all__ = ["PROTOCOLS", "ContactModel", "PourConfig", "Protocol"]


@dataclasses.dataclass(frozen=True)
class ContactModel:
    """Silbert's spring-dashpot parameters (module docstring), in m, d, g units."""

    kn: float = 2.0e5
    kt_ratio: float = 2.0 / 7.0
    gamma_n: float = 50.0
    gamma_t_ratio: float = 0.5
    dt: float = 1.0e-4

    def __post_init__(self) -> None:
        for name in ("kn", "kt_ratio", "gamma_n", "gamma_t_ratio", "dt"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0:
                raise ValueError(f"ContactModel: {name} must be > 0, got {v}")
        # a collision lasts ~ pi / sqrt(2 kn / m); resolve it with >= 10 steps
        if self.dt > math.pi / math.sqrt(2.0 * self.kn) / 10:
            raise ValueError(
                f"ContactModel: dt = {self.dt} resolves a collision with fewer than 10 steps"
            )

    @property
    def kt(self) -> float:
        return self.kn * self.kt_ratio

    @property
    def gamma_t(self) -> float:
        return self.gamma_n * self.gamma_t_ratio


@dataclasses.dataclass(frozen=True)
class Protocol:
    """How the cloud is prepared and let fall (module docstring).

    - `cloud_fraction`: volume fraction of the initial cloud (jittered cubic lattice);
    - `gap`: clearance between the base tops and the lowest cloud sphere (diameters);
    - `drag`: viscous drag rate gamma_drag during the fall (sqrt(g/d); 0: none).
    """

    cloud_fraction: float
    gap: float
    drag: float

    def __post_init__(self) -> None:
        if not 0.0 < float(self.cloud_fraction) <= 0.45:
            raise ValueError(
                f"Protocol: cloud_fraction must be in (0, 0.45] (a jittered cubic lattice "
                f"holds at most ~0.45 without overlaps), got {self.cloud_fraction}"
            )
        if not float(self.gap) >= 0 or not math.isfinite(float(self.gap)):
            raise ValueError(f"Protocol: gap must be >= 0, got {self.gap}")
        if not float(self.drag) >= 0 or not math.isfinite(float(self.drag)):
            raise ValueError(f"Protocol: drag must be >= 0, got {self.drag}")


PROTOCOLS: dict[str, Protocol] = {
    "rain": Protocol(cloud_fraction=0.1, gap=1.0, drag=0.0),
    "gentle": Protocol(cloud_fraction=0.3, gap=0.1, drag=4.0),
}


@dataclasses.dataclass(frozen=True)
class PourConfig:
    """One pour (module docstring).

    **Arguments:**

    - `n`: mobile spheres (>= 1); `lx`, `ly`: periodic box (diameters, each >= 3);
    - `friction`: Coulomb friction coefficient mu (>= 0), spheres and floor alike;
    - `protocol`: ``"rain"`` or ``"gentle"`` (`PROTOCOLS`);
    - `seed`: integer >= 0 (base, cloud positions);
    - `base_coverage`: area coverage of the rough base (random sequential adsorption at
      z = 1/2, as the simulator's `sim.random_base`), in (0, 0.547);
    - `ke_tol`: rest criterion, kinetic energy of a mobile sphere (m g d);
    - `moving_fraction`: fraction of the mobile spheres allowed above `ke_tol` at rest
      (at least one: `max_moving`);
    - `max_time`: longest simulated time (sqrt(d/g)) before the pour is stopped;
    - `contact`: the `ContactModel`.
    """

    n: int
    lx: float
    ly: float
    friction: float
    protocol: str
    seed: int
    base_coverage: float = 0.5
    ke_tol: float = 1.0e-8
    moving_fraction: float = 0.001
    max_time: float = 200.0
    contact: ContactModel = ContactModel()

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
            raise ValueError(f"PourConfig: n must be an integer >= 1, got {self.n!r}")
        for name in ("lx", "ly"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 3.0:
                raise ValueError(f"PourConfig: {name} must be >= 3 diameters, got {v}")
        mu = float(self.friction)
        if not math.isfinite(mu) or mu < 0:
            raise ValueError(f"PourConfig: friction must be >= 0, got {self.friction}")
        if self.protocol not in PROTOCOLS:
            raise ValueError(
                f"PourConfig: protocol must be one of {tuple(PROTOCOLS)}, got {self.protocol!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"PourConfig: seed must be an integer >= 0, got {self.seed!r}")
        if not 0.0 < float(self.base_coverage) < 0.547:
            raise ValueError(
                f"PourConfig: base_coverage must be in (0, 0.547), got {self.base_coverage}"
            )
        for name in ("ke_tol", "max_time"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v <= 0:
                raise ValueError(f"PourConfig: {name} must be > 0, got {v}")
        mf = float(self.moving_fraction)
        if not 0.0 <= mf < 1.0:
            raise ValueError(f"PourConfig: moving_fraction must be in [0, 1), got {mf}")
        if not isinstance(self.contact, ContactModel):
            raise TypeError("PourConfig: contact must be a ContactModel")

    def max_moving(self, n_mobile: int) -> int:
        """Mobile spheres allowed above `ke_tol` at rest: ``max(1, floor(f n))``."""
        return max(1, int(self.moving_fraction * n_mobile))

    @property
    def protocol_params(self) -> Protocol:
        return PROTOCOLS[self.protocol]

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)
