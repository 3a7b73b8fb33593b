"""The simulated comparison as a library function: parameters, the paper's defaults, assembly."""

from __future__ import annotations

import numpy as np
import pytest

from gtp.analysis.controllers import CONTROLLERS
from gtp.analysis.network import Network
from gtp.analysis.scenario import (
    PAPER_POSITIONS,
    PAPER_THETA0,
    PAPER_THETA_F,
    SimulationParameters,
    assemble,
    check_parameters,
    initial_angles,
    initial_positions,
    per_agent,
)
from gtp.analysis.simulation import layout
from gtp.core.fields import SIMULATION_FIELDS, document_field
from gtp.core.schemas.design import DesignDocument
from gtp.errors import InvalidDesign
from gtp.solvers.comparison import simulate_comparison
from tests.helpers import PAPER_AXIS, PAPER_PAIR, random_design
from tests.helpers import PAPER_NETWORK as PAPER_NET


def test_every_controller_has_state_blocks_in_the_step_model() -> None:
    """The one list of controllers: each has its blocks in the step model's layout, in order,
    and the document schema offers exactly these names."""
    lay = layout(CONTROLLERS, 3, 2)
    assert lay.systems == ("reference", *CONTROLLERS)
    schema = DesignDocument.model_json_schema()["$defs"]["SimulationSpec"]
    assert schema["properties"]["controllers"]["items"]["enum"] == list(CONTROLLERS)


def test_per_agent_values() -> None:
    params = SimulationParameters(k_p=3.0, k_v=[1, 2, 3, 4, 5, 6, 7])
    np.testing.assert_array_equal(per_agent(params, "k_p", 7), np.full(7, 3.0))
    np.testing.assert_array_equal(per_agent(params, "k_v", 7), np.arange(1.0, 8.0))
    # Left out: the paper's 5-agent values, agent i taking paper agent i mod 5.
    np.testing.assert_array_equal(per_agent(params, "delta", 7)[[0, 5, 6]], [-0.08, -0.08, 0.115])


@pytest.mark.parametrize(("params", "message"), [
    (SimulationParameters(k_v=[1.0, 2.0]), r"^k_v: needs one value per agent \(5\), got 2$"),
    (SimulationParameters(gamma_p=-1.0), r"^gamma_p: every value must be > 0$"),
    (SimulationParameters(step_times=101.0), r"^step_times: is a percentage"),
    (SimulationParameters(theta0=[3.0]), r"^theta0: needs one value per agent"),
])
def test_errors_name_the_parameter(params: SimulationParameters, message: str) -> None:
    with pytest.raises(InvalidDesign, match=message):
        check_parameters(params, 5)


def test_the_paper_defaults_reproduce_the_paper() -> None:
    np.testing.assert_allclose(initial_angles(SimulationParameters(), PAPER_THETA_F, 5),
                               PAPER_THETA0, atol=1e-15)
    x0, source = initial_positions(None, 5, 3, seed=0)
    assert source.startswith("paper") and x0.tolist() == [list(p) for p in PAPER_POSITIONS]


def test_initial_positions_elsewhere_are_seeded() -> None:
    a, source = initial_positions(None, 6, 2, seed=4)
    b, _ = initial_positions(None, 6, 2, seed=4)
    assert "seed 4" in source and a.shape == (6, 2) and np.array_equal(a, b)
    assert np.all(np.abs(a) <= 10.0)
    with pytest.raises(InvalidDesign, match=r"^x0: must be 6 rows"):
        initial_positions(np.zeros((5, 2)), 6, 2, seed=0)


def test_raw_mrac_beyond_its_stable_step_is_refused_naming_dt() -> None:
    params = SimulationParameters(dt=0.02, normalized=False, controllers=("mrac",))
    with pytest.raises(InvalidDesign, match=r"^dt: .*raw.*0\.01224.*agent 3"):
        assemble(PAPER_NET, PAPER_PAIR, params)


@pytest.mark.parametrize(("seed", "n", "dimension"), [(0, 4, 3), (1, 6, 2), (2, 8, 3)])
def test_assembly_on_generated_designs(seed: int, n: int, dimension: int) -> None:
    lap, pair = random_design(seed, n)
    net = Network(lap, PAPER_AXIS, dimension)
    sc = assemble(net, pair, SimulationParameters(t_sim=1.0, seed=seed))
    assert sc.model.theta0.shape == (n,) and sc.x0.shape == (n, dimension)
    assert sc.disturbance.step_times.max() <= 1.0
    # MRAC runs, or is reported not applicable with the agent whose reference is not Hurwitz.
    assert ("mrac" in sc.controllers) != ("mrac" in sc.not_applicable)
    assert set(sc.controllers) | set(sc.not_applicable) == set(CONTROLLERS)


@pytest.mark.parametrize(("seed", "n", "dimension"), [(3, 5, 2), (4, 7, 3)])
def test_simulated_comparison_on_generated_designs(seed: int, n: int, dimension: int) -> None:
    """Short runs: the reference is the nominal pattern, so a disturbance-free fixed-gain run
    with theta(0) = theta_f keeps both modes exactly; DOB keeps them too."""
    lap, pair = random_design(seed, n)
    net = Network(lap, PAPER_AXIS, dimension)
    quiet = SimulationParameters(t_sim=0.5, controllers=("dob", "fixed"), delta=0.0,
                                 step_sizes=0.0, noise_std=0.0, theta0=[pair.theta_f] * n)
    run = simulate_comparison(net, pair, quiet, segments=4)
    assert run.trajectory.times[-1] == pytest.approx(0.5)
    fixed = run.metrics["fixed"].overall
    assert fixed.max_error == pytest.approx(0.0, abs=1e-9) and fixed.kept
    assert run.metrics["dob"].overall.kept


def test_the_edge_maps_parameters_to_document_fields() -> None:
    assert document_field("k_p", SIMULATION_FIELDS) == "simulation.k_p"
    assert document_field("x0", SIMULATION_FIELDS) == "initial_positions"
    assert document_field("tolerance[2]", SIMULATION_FIELDS) == "uncertainty.tolerance[2]"
    assert document_field("pair", SIMULATION_FIELDS) == "pair"
