"""The nominal gas model's constants in one layout: ``G_*`` is the order of ``params.GAS_MODEL_FIELDS``, and the
constant vectors that start with that block (EPPC's ``c``, the estimator's ``cfg``) put their own slots after it,
so a field added to the list cannot overwrite one of theirs."""

from __future__ import annotations

import types

import numpy as np

from impact_gym.baselines import eppc_model
from impact_gym.baselines.estimation import EstimatorParams, StateEstimator, estimator
from impact_gym.physics import params
from impact_gym.physics.params import GAS_MODEL_FIELDS, N_GAS, AbsorberParams, gas_model_constants

#: Every ``G_*`` index and the ``AbsorberParams`` field it must stand for.
G_FIELDS = {
    "G_AREA": "piston_area_m2",
    "G_V1_0": "top_volume0_m3",
    "G_V2_0": "bottom_volume0_m3",
    "G_KAPPA": "kappa",
    "G_R": "gas_constant_j_kgk",
    "G_CD": "discharge_coefficient",
    "G_RLAM": "laminar_pressure_ratio",
}
#: The constant vectors' names of the gas block: ``G_*`` name -> (EPPC's ``C_*``, the estimator's ``K_*``).
ALIASES = {
    "G_AREA": ("C_AREA", "K_AREA"),
    "G_V1_0": ("C_V1_0", "K_V1"),
    "G_V2_0": ("C_V2_0", "K_V2"),
    "G_KAPPA": ("C_KAPPA", "K_KAPPA"),
    "G_R": ("C_R", "K_R"),
    "G_CD": ("C_CD", "K_CD"),
    "G_RLAM": ("C_RLAM", "K_RLAM"),
}


def _slots(module: types.ModuleType, prefix: str) -> dict[str, int]:
    return {name: value for name, value in vars(module).items()
            if name.startswith(prefix) and isinstance(value, int) and not isinstance(value, bool)}


def _own_slots_after_gas(module: types.ModuleType, prefix: str, gas_names: set[str], size: int) -> None:
    slots = _slots(module, prefix)
    assert gas_names <= set(slots)
    own = sorted(value for name, value in slots.items() if name not in gas_names)
    assert own == list(range(N_GAS, size)), f"{prefix}* own slots {own} do not follow the gas block of {N_GAS}"


def test_g_indices_name_their_fields():
    absorber = AbsorberParams()
    constants = gas_model_constants(absorber)
    for g_name, field in G_FIELDS.items():
        assert GAS_MODEL_FIELDS[getattr(params, g_name)][0] == field
        assert constants[getattr(params, g_name)] == getattr(absorber, field)
    assert sorted(getattr(params, g_name) for g_name in G_FIELDS) == list(range(N_GAS))


def test_constant_vectors_alias_the_gas_block():
    for g_name, (c_name, k_name) in ALIASES.items():
        assert getattr(eppc_model, c_name) == getattr(params, g_name)
        assert getattr(estimator, k_name) == getattr(params, g_name)


def test_eppc_own_slots_start_after_the_gas_block():
    _own_slots_after_gas(eppc_model, "C_", {c for c, _ in ALIASES.values()}, eppc_model.N_C)
    absorber = AbsorberParams()
    c = eppc_model.model_constants(absorber, valve_area_max_m2=3.1e-5, control_period_s=1.1e-4,
                                   equivalent_mass_cap_kg=47.0, force_threshold_n=13.0, stop_velocity_m_s=0.07,
                                   stroke_margin_m=0.002, valve_rate_limit_m2_s=0.9, horizon_steps=3.0)
    np.testing.assert_array_equal(c[:N_GAS], gas_model_constants(absorber))
    assert c[eppc_model.C_CD] == absorber.discharge_coefficient
    expected = {"C_AMAX": 3.1e-5, "C_STROKE": absorber.stop_position_m - 0.002, "C_DT": 1.1e-4,
                "C_MU_MIN": 1.0 / 47.0, "C_F_MIN": 13.0, "C_V_STOP": 0.07, "C_RATE": 0.9, "C_HORIZON": 3.0}
    for name, value in expected.items():
        assert c[getattr(eppc_model, name)] == value, name


def test_estimator_own_slots_start_after_the_gas_block():
    _own_slots_after_gas(estimator, "K_", {k for _, k in ALIASES.values()}, estimator.N_K)
    absorber = AbsorberParams()
    cfg = StateEstimator(EstimatorParams(), absorber, 3.1e-5, 1.1e-4).cfg
    assert cfg.shape == (estimator.N_K,)
    np.testing.assert_array_equal(cfg[:N_GAS], gas_model_constants(absorber))
    assert cfg[estimator.K_R] == absorber.gas_constant_j_kgk
    expected = {"K_DT": 1.1e-4, "K_AMAX": 3.1e-5, "K_P0": absorber.pressure0_pa, "K_T0": absorber.temperature0_k,
                "K_MU_MIN": 1e-3}
    for name, value in expected.items():
        assert cfg[getattr(estimator, name)] == value, name
