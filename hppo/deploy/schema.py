"""The schema of ``controller.json`` and of a measurement: what :mod:`hppo.deploy` accepts.

:func:`read` loads an export folder's ``controller.json`` and checks every field
below; :func:`measurement` checks what :meth:`~hppo.deploy.DeployedController.step`
is given.  Each refusal is a :class:`DeployError` (a ``ValueError``) with a one-line
message naming the field, the value and what is allowed.  ``hppo export`` writes
every field; "info" fields are not used by the runtime but checked for type (and,
where they restate the plant, for agreement).

Top level
    ``format`` ``"hppo-controller"``; ``format_version`` integer in [1, 1];
    ``source`` (info) object; ``controller`` ``ppo`` | ``hybrid`` | ``energy`` |
    ``lqr`` | ``smc``, with exactly its sections: ppo: ``policy``; hybrid:
    ``policy``, ``balancer``, ``switch``; energy: ``swingup``, ``balancer``,
    ``switch``; lqr: ``balancer`` of kind lqr; smc: ``balancer`` of kind smc_*.
    ``action_repeat`` integer >= 1 with ``action_repeat * plant.dt <= 1 s``.
``plant``
    ``name`` ``cartpole`` | ``acrobot`` | ``pendubot``; ``params`` exactly the fields of
    the plant's parameter dataclass (:class:`hppo.plants.cartpole.CartPoleParams`,
    :class:`hppo.plants.acrobot.AcrobotParams`, the pendubot's too: SI units), each
    finite and in its field's bound (masses, lengths, gravity > 0; inertias, viscous friction >= 0);
    ``dt`` in (0, 1] s, the control period; ``integrator`` ``rk4`` | ``euler``;
    ``substeps`` integer in [1, 1000]; each integration step ``dt / substeps`` no
    longer than the plant's fastest time constant (:class:`hppo.plants.base.Plant`);
    ``input_limit`` in (0, 1e4] N (cart-pole) or N m (acrobot); ``velocity_limit``
    null or 2 numbers > 0 (each rate's clip); ``upright`` and ``angle_index`` the
    plant's own; info: ``preset`` (string or null), ``input`` (string), ``state``
    and ``observation`` (the plant's channel names), the cart-pole's
    ``track_limit`` > 0 m.
``estimator``
    ``kind`` ``none`` | ``kalman``; kalman: ``channels`` 1-4 distinct integers in
    [0, 3] (the measured channels), ``M`` the gain, 4 rows of ``len(channels)``
    finite numbers (6 for a disturbance observer: the last two the generalised forces');
    ``delay_steps`` an integer in [0, 100000] (the measurement delay it predicts through,
    in periods) or a list of 1-100 distinct such integers (a bank, with ``delay_memory``
    > 0 s and ``delay_switch`` in (0, 1]: the member of least innovations is told);
    info: ``measured`` (string), ``process_std`` >= 0, ``design_sensor_std`` 4 numbers
    >= 0 (a bank's innovations are weighed by them), ``poles`` 4 finite ``[re, im]`` (an
    observer's 5 or 6), ``disturbance_std`` >= 0, ``disturbance_joints`` (string).
``policy``
    ``file`` a plain file name ending in ``.onnx`` (letters, digits, ``.``, ``_``,
    ``-``; no path separator, no ``..``) of a file in the export folder;
    ``obs_dim`` the plant's observation length (5 cart-pole, 6 acrobot and pendubot); info:
    ``observation``, ``output`` (strings), ``action`` ``continuous`` | ``discrete``,
    ``normalized_inside`` (bool).  onnxruntime must load the file, and it must map a
    float32 observation ``(1, obs_dim)`` to one finite input (:mod:`hppo.deploy.policy`).
``balancer``
    ``lqr``: ``K`` 4 finite numbers [input per state unit].  ``smc_designed``: ``c``
    4 finite numbers, ``k`` > 0 [1/s], ``eta`` >= 0, ``phi`` > 0,
    ``min_gain_ratio`` in (0, 1].  ``smc_paper``: ``pairs`` one ``[angle, rate]``
    per angle of the plant (its angle channels in order, distinct rate channels),
    ``lambdas``, ``gains``, ``weights`` one finite number per pair, ``error_sign``
    -1 or 1, ``eta`` >= 0, ``phi`` > 0.
``swingup``
    ``energy_cartpole`` (cart-pole only): ``energy_gain`` > 0 [m/s^2],
    ``position_gain`` >= 0 [1/s^2], ``velocity_gain`` >= 0 [1/s], ``accel_limit``
    > 0 [m/s^2], ``smoothing`` >= 0 [rad/s], ``upright_energy`` (``m_p g l`` [J])
    and ``pole_inertia_pivot`` (``I + m_p l^2`` [kg m^2]) as the plant's params give
    them (relative 1e-9).  ``energy_acrobot`` (acrobot only): ``variant`` ``hybrid``
    | ``xin_kaneda`` | ``atan`` | ``energy``; ``kp``, ``kd``, ``alpha``,
    ``rate_scale``, ``xk_kd``, ``xk_kp``, ``xk_kv`` > 0; ``kick`` >= 0 [N m];
    ``energy_gain`` > 0 (``Infinity`` allowed, but not for variant ``energy``);
    ``top_energy``, ``bottom_energy`` the plant's energies upright and hanging [J]
    (relative 1e-9); ``bottom_energy <= pump_energy <= top_energy <= excess_energy``.
    ``energy_pendubot`` (pendubot only): ``kp``, ``kd``, ``energy_gain`` > 0;
    ``top_energy`` the plant's energy upright [J] (relative 1e-9).
``switch``
    ``verticality``: ``threshold`` in (-1, 1], ``latch`` bool, ``release`` null
    exactly when latched, else in [-1, threshold].  ``levelset``: ``P`` 4 x 4
    symmetric positive definite, ``c`` > 0, ``release_c`` null (latched) or >= c.
    Either may have ``handover`` >= 0 [s] (absent: 0): at a switch to the balancer the
    input goes on from the one applied, the difference shrinking by
    ``exp(-dt / handover)`` each period.

Every number is finite (the one ``Infinity`` above aside); integers are JSON integers.
A measurement is the state's 4 channels as finite numbers (shape ``(4,)``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from hppo.deploy.checks import (
    DeployError,
    choice,
    fail,
    integer,
    keys,
    kind_of,
    listed,
    matrix,
    number,
    obj,
    same,
    show,
    typed,
    vector,
)
from hppo.deploy.plants import PLANTS as MODELS
from hppo.plants import PLANTS
from hppo.plants.base import MAX_DT, MAX_INPUT_LIMIT, MAX_SUBSTEPS, Plant

#: the format of controller.json this runtime reads
FORMAT = "hppo-controller"
FORMAT_VERSION = 1
#: the longest control period, and the longest policy period action_repeat * dt [s], the
#: largest input limit and the most substeps: the plants' own (:mod:`hppo.plants.base`)
#: each controller's sections (the others must be absent) and its balancers' kinds
SECTIONS = {"ppo": ("policy",), "hybrid": ("policy", "balancer", "switch"),
            "energy": ("swingup", "balancer", "switch"), "lqr": ("balancer",),
            "smc": ("balancer",)}  # fmt: skip
BALANCERS = {"lqr": ("lqr",), "smc": ("smc_designed", "smc_paper")}
ALL_BALANCERS = ("lqr", "smc_designed", "smc_paper")
#: each plant's own settings (info: the runtime does not use them), > 0, and their units
PLANT_SETTINGS: dict[str, dict[str, str]] = {"cartpole": {"track_limit": "m"}, "acrobot": {},
                                             "pendubot": {}}  # fmt: skip
SWINGUPS = {"cartpole": "energy_cartpole", "acrobot": "energy_acrobot",
            "pendubot": "energy_pendubot"}  # fmt: skip
ACROBOT_VARIANTS = ("hybrid", "xin_kaneda", "atan", "energy")
#: a policy file's name: no path, no hidden file, no ".."
FILE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*\.onnx")
#: the swing-ups' numbers: the lower bound and whether it is strict (None: any finite)
CARTPOLE_SWINGUP = {"energy_gain": (0.0, True), "position_gain": (0.0, False),
                    "velocity_gain": (0.0, False), "accel_limit": (0.0, True),
                    "smoothing": (0.0, False), "upright_energy": (0.0, True),
                    "pole_inertia_pivot": (0.0, True)}  # fmt: skip
ACROBOT_SWINGUP = {"kp": (0.0, True), "kd": (0.0, True), "alpha": (0.0, True),
                   "energy_gain": (0.0, True), "kick": (0.0, False), "rate_scale": (0.0, True),
                   "xk_kd": (0.0, True), "xk_kp": (0.0, True), "xk_kv": (0.0, True),
                   "top_energy": None, "bottom_energy": None, "pump_energy": None,
                   "excess_energy": None}  # fmt: skip
PENDUBOT_SWINGUP = {"kp": (0.0, True), "kd": (0.0, True), "energy_gain": (0.0, True),
                    "top_energy": None}  # fmt: skip
Bound = tuple[float, bool] | None


def _plant(p: dict[str, Any]) -> Plant[Any]:
    """The plant section checked; the hppo plant it describes (its own checks passed)."""
    name = choice(p.get("name"), "plant.name", tuple(MODELS))
    keys(p, "plant", ("name", "params", "dt", "integrator", "substeps", "input_limit",
                       "upright", "angle_index"),
          ("preset", "velocity_limit", "input", "state", "observation",
           *PLANT_SETTINGS.get(name, {})))  # fmt: skip
    params_cls, cls = MODELS[name][0], PLANTS[name]
    fields = dataclasses.fields(params_cls)
    raw = obj(p["params"], "plant.params")
    keys(raw, "plant.params", tuple(f.name for f in fields))
    values = {}
    for f in fields:  # each field's bound and unit, from the dataclass's metadata
        lo, meta = float(f.metadata.get("min", -math.inf)), f.metadata
        values[f.name] = number(raw[f.name], f"plant.params.{f.name}",
                                lo if math.isfinite(lo) else None, None,
                                bool(meta.get("strict")), str(meta.get("unit", "")))  # fmt: skip
    dt = number(p["dt"], "plant.dt", 0.0, MAX_DT, True, "s")
    vlim = p.get("velocity_limit")
    if vlim is not None:
        vlim = vector(vlim, "plant.velocity_limit", len(cls.rate_index), 0.0, True)
    try:
        params = params_cls(**values)
    except ValueError as e:
        raise DeployError(f"plant.params: {e}") from None
    settings: dict[str, Any] = {
        "dt": dt, "velocity_limit": None if vlim is None else tuple(vlim),
        "preset": typed(p.get("preset"), "plant.preset", str, "a string", none=True),
        "integrator": choice(p["integrator"], "plant.integrator", ("rk4", "euler")),
        "substeps": integer(p["substeps"], "plant.substeps", 1, MAX_SUBSTEPS),
        "input_limit": number(p["input_limit"], "plant.input_limit", 0.0, MAX_INPUT_LIMIT, True,
                              cls.input_unit),
        **{k: number(p[k], f"plant.{k}", 0.0, None, True, unit)
           for k, unit in PLANT_SETTINGS.get(name, {}).items() if k in p}}  # fmt: skip
    try:
        with np.errstate(all="ignore"):
            plant = cls(params, **settings)
    except (ValueError, ArithmeticError) as e:  # its messages name the setting: "plant dt=..."
        raise DeployError(str(e) if str(e).startswith("plant") else f"plant: {e}") from None
    if vector(p["upright"], "plant.upright", 4) != [float(v) for v in plant.upright]:
        fail("plant.upright", f"the {name}'s upright state {plant.upright.tolist()}", p["upright"])
    if p["angle_index"] != list(plant.angle_index):
        fail("plant.angle_index", f"the {name}'s angle channels {list(plant.angle_index)}",
              p["angle_index"])  # fmt: skip
    typed(p.get("input", ""), "plant.input", str, "a string")
    for key, names in (("state", plant.state_names), ("observation", plant.obs_names)):  # type: ignore[attr-defined]
        if key in p and p[key] != list(names):
            fail(f"plant.{key}", f"the {name}'s channel names {list(names)}", p[key])
    return plant


def _estimator(e: dict[str, Any]) -> None:
    info = ("measured", "process_std", "design_sensor_std", "poles", "disturbance_std",
            "disturbance_joints")  # fmt: skip
    if kind_of(e, "estimator", ("none", "kalman")) == "none":
        keys(e, "estimator", ("kind",))
        return
    keys(e, "estimator", ("kind", "channels", "M"),
         (*info, "delay_steps", "delay_memory", "delay_switch"))  # fmt: skip
    bank = isinstance(e.get("delay_steps"), list)
    if bank:  # a bank of filters, one per delay, in periods
        steps = listed(e["delay_steps"], "estimator.delay_steps", None, "periods")
        if not (1 <= len(steps) <= 100 and len(set(map(repr, steps))) == len(steps)):
            fail("estimator.delay_steps", "1 to 100 distinct delays in periods", steps)
        for i, d in enumerate(steps):
            integer(d, f"estimator.delay_steps[{i}]", 0, 100_000)
        number(e.get("delay_memory", 2.0), "estimator.delay_memory", 0.0, None, strict=True,
               unit=" s")  # fmt: skip
        number(e.get("delay_switch", 0.5), "estimator.delay_switch", 0.0, 1.0, strict=True)
    elif "delay_memory" in e or "delay_switch" in e:
        fail("estimator.delay_memory", "only with a bank (delay_steps a list)",
             e.get("delay_memory", e.get("delay_switch")))  # fmt: skip
    elif "delay_steps" in e:  # the measurement delay the filter predicts through, in periods
        integer(e["delay_steps"], "estimator.delay_steps", 0, 100_000)
    ch = listed(e["channels"], "estimator.channels", None, "channel numbers")
    if not (1 <= len(ch) <= 4 and len(set(map(repr, ch))) == len(ch)):
        fail("estimator.channels", "1 to 4 distinct channels", ch)
    for i, c in enumerate(ch):
        integer(c, f"estimator.channels[{i}]", 0, 3)
    # six rows: a disturbance observer's gain, its last two the generalised forces'
    observer = isinstance(e["M"], list) and len(e["M"]) == 6
    matrix(e["M"], "estimator.M", 6 if observer else 4, len(ch))
    typed(e.get("measured", ""), "estimator.measured", str, "a string")
    if "process_std" in e:
        number(e["process_std"], "estimator.process_std", 0.0)
    if "design_sensor_std" in e:
        vector(e["design_sensor_std"], "estimator.design_sensor_std", 4, 0.0)
    if "poles" in e:  # an observer's: the state's and one per force it estimates
        counts = (5, 6) if observer else (4,)
        poles = listed(e["poles"], "estimator.poles", None, "[re, im] pairs")
        if len(poles) not in counts:
            fail("estimator.poles", f"{' or '.join(map(str, counts))} [re, im] pairs", poles)
        matrix(poles, "estimator.poles", len(poles), 2)
    if "disturbance_std" in e:
        number(e["disturbance_std"], "estimator.disturbance_std", 0.0)
    if "disturbance_joints" in e:
        typed(e["disturbance_joints"], "estimator.disturbance_joints", str, "a string")


def _policy(pol: dict[str, Any], folder: Path, plant: Plant[Any]) -> None:
    keys(pol, "policy", ("file", "obs_dim"), ("observation", "output", "action",
                                               "normalized_inside"))  # fmt: skip
    name = pol["file"]
    if not (isinstance(name, str) and FILE_NAME.fullmatch(name) and ".." not in name):
        fail("policy.file", "a plain file name ending in .onnx in the export folder (letters, "
              "digits, '.', '_', '-'; no path, no '..')", name)  # fmt: skip
    path = folder / name
    if not (path.is_file() and path.resolve().parent == folder.resolve()):
        raise DeployError(f"policy.file: there is no file {name!r} in {folder}")
    names: tuple[str, ...] = plant.obs_names  # type: ignore[attr-defined]
    if pol["obs_dim"] != len(names) or isinstance(pol["obs_dim"], bool):
        fail("policy.obs_dim", f"{len(names)}, the length of the {plant.name}'s observation",
              pol["obs_dim"])  # fmt: skip
    for key in ("observation", "output"):
        typed(pol.get(key, ""), f"policy.{key}", str, "a string")
    choice(pol.get("action", "continuous"), "policy.action", ("continuous", "discrete"))
    typed(pol.get("normalized_inside", False), "policy.normalized_inside", bool, "true or false")


def _balancer(b: dict[str, Any], kinds: tuple[str, ...], plant: Plant[Any]) -> None:
    kind = kind_of(b, "balancer", kinds)
    if kind == "lqr":
        keys(b, "balancer", ("kind", "K"))
        vector(b["K"], "balancer.K", 4)
        return
    if kind == "smc_designed":
        keys(b, "balancer", ("kind", "c", "k", "eta", "phi", "min_gain_ratio"))
    else:
        keys(b, "balancer", ("kind", "pairs", "lambdas", "gains", "weights", "error_sign", "eta",
                              "phi"))  # fmt: skip
    number(b["eta"], "balancer.eta", 0.0)
    number(b["phi"], "balancer.phi", 0.0, None, True)
    if kind == "smc_designed":
        vector(b["c"], "balancer.c", 4)
        number(b["k"], "balancer.k", 0.0, None, True, "1/s")
        number(b["min_gain_ratio"], "balancer.min_gain_ratio", 0.0, 1.0, True)
        return
    angles = list(plant.angle_index)
    pairs = listed(b["pairs"], "balancer.pairs", len(angles), "[angle, rate] channel pairs")
    for i, pr in enumerate(pairs):
        listed(pr, f"balancer.pairs[{i}]", 2, "channels")
        for j, c in enumerate(pr):
            integer(c, f"balancer.pairs[{i}][{j}]", 0, 3)
    rates = [pr[1] for pr in pairs]
    distinct = len(set(rates)) == len(rates) and not set(rates) & set(angles)
    if [pr[0] for pr in pairs] != angles or not distinct:
        fail("balancer.pairs", f"one [angle, rate] per angle channel {angles}, the rates "
              "distinct non-angle channels", pairs)  # fmt: skip
    for key in ("lambdas", "gains", "weights"):
        vector(b[key], f"balancer.{key}", len(angles))
    if b["error_sign"] not in (-1, 1) or isinstance(b["error_sign"], bool):
        fail("balancer.error_sign", "-1 or 1", b["error_sign"])


def _swingup(s: dict[str, Any], plant: Plant[Any]) -> None:
    kind = kind_of(s, "swingup", (SWINGUPS[plant.name],))
    tables: dict[str, Any] = {
        "energy_cartpole": CARTPOLE_SWINGUP, "energy_acrobot": ACROBOT_SWINGUP,
        "energy_pendubot": PENDUBOT_SWINGUP}  # fmt: skip
    table: dict[str, Bound] = dict(tables[kind])
    variant = None
    if kind == "energy_acrobot":
        keys(s, "swingup", ("kind", "variant", *table))
        variant = choice(s["variant"], "swingup.variant", ACROBOT_VARIANTS)
    else:
        keys(s, "swingup", ("kind", *table))
    v: dict[str, float] = {}
    for key, bound in table.items():
        if key == "energy_gain" and variant not in (None, "energy") and s[key] == math.inf:
            v[key] = math.inf  # Spong's plain pumping (AcrobotEnergySwingUp)
            continue
        lo, strict = bound if bound is not None else (None, False)
        v[key] = number(s[key], f"swingup.{key}", lo, None, strict)
    p = plant.params
    if kind == "energy_cartpole":
        same(v["upright_energy"], float(p.polemass_length * p.gravity),
              "swingup.upright_energy", "the plant's m_p g l")  # fmt: skip
        same(v["pole_inertia_pivot"], float(p.pole_inertia_pivot),  # type: ignore[attr-defined]
              "swingup.pole_inertia_pivot", "the plant's I + m_p l^2")  # fmt: skip
        return
    same(v["top_energy"], float(plant.energy(plant.upright[None])[0]), "swingup.top_energy",
          "the plant's energy upright")  # fmt: skip
    if kind == "energy_pendubot":
        return
    same(v["bottom_energy"], float(plant.energy(plant.hanging[None])[0]),
          "swingup.bottom_energy", "the plant's energy hanging")  # fmt: skip
    if not v["bottom_energy"] <= v["pump_energy"] <= v["top_energy"]:
        fail("swingup.pump_energy", "in [bottom_energy, top_energy]", s["pump_energy"])
    if not v["excess_energy"] >= v["top_energy"]:
        fail("swingup.excess_energy", ">= top_energy", s["excess_energy"])


def _handover(w: dict[str, Any]) -> None:
    if "handover" in w:
        number(w["handover"], "switch.handover", 0.0, None, unit="s")


def _switch(w: dict[str, Any]) -> None:
    if kind_of(w, "switch", ("verticality", "levelset")) == "verticality":
        keys(w, "switch", ("kind", "threshold", "release", "latch"), ("handover",))
        _handover(w)
        th = number(w["threshold"], "switch.threshold", -1.0, 1.0, True)
        latch = typed(w["latch"], "switch.latch", bool, "true or false")
        if w["release"] is None and not latch:
            fail("switch.release", "a number when switch.latch is false", None)
        if w["release"] is not None:
            if latch:
                fail("switch.release", "null when switch.latch is true", w["release"])
            number(w["release"], "switch.release", -1.0, th)
        return
    keys(w, "switch", ("kind", "P", "c", "release_c"), ("handover",))
    _handover(w)
    P = matrix(w["P"], "switch.P", 4, 4)
    with np.errstate(all="ignore"):
        ok = np.allclose(P, P.T) and bool(np.linalg.eigvalsh(0.5 * (P + P.T)).min() > 0)
    if not ok:
        fail("switch.P", "symmetric positive definite", w["P"])
    c = number(w["c"], "switch.c", 0.0, None, True)
    if w["release_c"] is not None:
        number(w["release_c"], "switch.release_c", c)


def check(spec: Any, folder: Path) -> None:
    """Check ``controller.json``'s content ``spec`` of the export ``folder`` (the schema above).

    Raises
    ------
    DeployError
        At the first field that is not as the schema says.
    """
    d = obj(spec, "controller.json")
    keys(d, "controller.json", ("format", "format_version", "controller", "plant",
                                 "estimator", "action_repeat"),
          ("source", "policy", "balancer", "swingup", "switch"))  # fmt: skip
    if d["format"] != FORMAT:
        fail("format", repr(FORMAT), d["format"])
    integer(d["format_version"], "format_version", 1, FORMAT_VERSION)
    if "source" in d:
        obj(d["source"], "source")
    kind = choice(d["controller"], "controller", tuple(SECTIONS))
    plant = _plant(obj(d["plant"], "plant"))
    _estimator(obj(d["estimator"], "estimator"))
    most = max(1, math.floor(MAX_DT / plant.dt * (1 + 1e-12)))
    integer(d["action_repeat"], "action_repeat", 1, most,
             f" (action_repeat * plant.dt <= {MAX_DT:g} s)")  # fmt: skip
    for section in ("policy", "balancer", "swingup", "switch"):
        if (section in d) != (section in SECTIONS[kind]):
            need = "needs a" if section in SECTIONS[kind] else "takes no"
            raise DeployError(f"controller {kind!r} {need} {section!r} section")
        if section in d:
            obj(d[section], section)
    if "policy" in d:
        _policy(d["policy"], folder, plant)
    if "balancer" in d:
        _balancer(d["balancer"], BALANCERS.get(kind, ALL_BALANCERS), plant)
    if "swingup" in d:
        _swingup(d["swingup"], plant)
    if "switch" in d:
        _switch(d["switch"])


def read(folder: Path) -> dict[str, Any]:
    """The checked content of ``folder/controller.json``.

    Raises
    ------
    DeployError
        If it cannot be read, is not JSON or not as the schema says (its path first).
    """
    path = folder / "controller.json"
    if not path.is_file():
        raise DeployError(f"there is no controller.json in {folder} (give a folder hppo export "
                          "wrote)")  # fmt: skip
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        raise DeployError(f"{path} is not a readable JSON file: {show(str(e))}") from None
    try:
        check(spec, folder)
    except DeployError as e:
        raise DeployError(f"{path}: {e}") from None
    return spec  # type: ignore[no-any-return]
