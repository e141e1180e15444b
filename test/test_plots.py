"""Every plot function on small data: each visible axis is labelled with a unit, every axis
with several lines has a legend, the spectrum marks the dominant and predicted frequency,
the switching timeline keeps armed and fired apart, the heat map shows its values and the
fallen cells, trial ticks are integers, paths have start and end markers in mm."""
import re

import numpy as np
import pytest

from ebert_control.analysis import plots

UNIT = re.compile(r"\[[^\]]+\]")
COUNTS = {"trial", "singular value index"}          # integer counts: no unit


def axes_of(fig):
    """The figure's visible data axes (colour bars excluded)."""
    return [a for a in fig.axes if a.get_visible() and a.get_label() != "<colorbar>"]


def categorical(labels) -> bool:
    """Tick labels that are names (switching states, postures, modes), not numbers."""
    texts = [t.get_text().replace("\u2212", "-") for t in labels if t.get_text()]
    return bool(texts) and not all(re.fullmatch(r"[-+0-9.e]+", t) for t in texts)


def check_labelled(fig):
    fig.canvas.draw()                              # renders without error, and lays out the ticks
    axes = axes_of(fig)
    assert axes
    for ax in axes:
        y = ax.get_ylabel()
        assert y and (UNIT.search(y) or categorical(ax.get_yticklabels())), f"y label without a unit: {y!r}"
        xlabels = [a.get_xlabel() for a in ax.get_shared_x_axes().get_siblings(ax)]
        assert any(UNIT.search(x) or x in COUNTS for x in xlabels) or categorical(ax.get_xticklabels()), \
            f"x axis without a unit: {xlabels}"
        labelled = [h for h in ax.get_lines() + list(ax.collections) if not h.get_label().startswith("_")]
        if len(labelled) > 1 and not categorical(ax.get_yticklabels()):   # band rows are named on the axis
            assert ax.get_legend() is not None, f"{len(labelled)} labelled artists and no legend: {y}"
    return axes


T = np.arange(0, 2, 0.001)
XD = 0.1 * np.sin(2 * np.pi * 3 * T)
STATE = np.where(np.sin(2 * np.pi * 6 * T) > 0.5, 2, np.where(np.sin(2 * np.pi * 6 * T) > 0, 1, 0))


def test_switching_bands_keep_armed_and_fired_apart():
    from matplotlib.figure import Figure

    ax = Figure().subplots()
    plots.switching_bands(ax, T, STATE)
    rows = {c.get_label(): c for c in ax.collections}
    assert set(rows) == {"armed", "fired"}
    ys = {name: c.get_paths()[0].vertices[:, 1].min() for name, c in rows.items()}
    assert abs(ys["armed"] - ys["fired"]) >= 0.8                      # separate rows, never stacked
    fired_runs = plots._intervals(T, STATE == 2)
    assert len(fired_runs) == 12 and all(w > 0 for _, w in fired_runs)


def test_run_plots():
    armed, fired = (STATE == 1).astype(float), (STATE == 2).astype(float)
    check_labelled(plots.tau_z_timeline(T, -XD, XD, 0.05 * fired, armed, fired))
    check_labelled(plots.theta_q(T, np.zeros((len(T), 3)), T, np.ones((len(T), 3)), ("a", "b", "c")))


def test_spectrum_marks_dominant_and_predicted_frequency():
    f = np.linspace(0, 20, 200)
    fig = plots.spectrum(f, np.exp(-(f - 3.2) ** 2), dominant=3.2, predicted=3.335)
    (ax,) = check_labelled(fig)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "dominant 3.200 Hz" in labels and "predicted (linear) 3.335 Hz" in labels
    assert ax.get_xlabel() == "frequency [Hz]"


def test_sub_millimetre_paths_are_in_mm_with_start_and_end():
    x, y = 1.0 + 3e-4 * np.cos(T), 2.0 + 2e-4 * np.sin(T)
    (ax,) = check_labelled(plots.trunk_path(x, y))
    assert ax.get_xlabel() == "x from start [mm]"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["path", "start", "end"]
    assert max(abs(v) for v in ax.get_lines()[0].get_xdata()) < 1.0          # relative to the start, mm
    (ax,) = check_labelled(plots.trunk_path(np.linspace(0, 2, 50), np.zeros(50)))
    assert ax.get_xlabel() == "x from start [m]"


def test_experiment_plots():
    check_labelled(plots.excite(T, XD * 0.01, -XD, 0.05 * (STATE == 2), STATE, 0.4 + 0 * T, 0.35 + 0 * T, "fr_hip",
                                "excite"))
    check_labelled(plots.step(T, 1e-3 * T, 1e-4 * T, XD, STATE, "step"))


def test_study_plot_has_integer_trial_ticks():
    n = np.arange(7)
    fig = plots.study(n, 0.01 * n, n % 3 != 0, np.where(n % 3 != 0, 0.01 * n, -1.0), published_velocity=0.0,
                      title="s")
    (ax,) = check_labelled(fig)
    ticks = [t for t in ax.get_xticks() if ax.get_xlim()[0] <= t <= ax.get_xlim()[1]]
    assert ticks and all(float(t).is_integer() for t in ticks)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "fell (scored -1 m/s)" in labels and "best so far" in labels


def test_grid_heat_map_shows_values_and_fallen_cells():
    dx = np.array([[1.5, -2.0], [np.nan, 30.0]])
    fell = np.array([[False, True], [False, False]])
    fig = plots.grid(["grid_0000", "grid_0001"], (1, 4), dx, fell, 40.0, forward_min_mm=40)
    (ax,) = check_labelled(fig)
    texts = sorted(t.get_text() for t in ax.texts)
    assert texts == ["+1.5", "+30.0", "-2.0*"]                             # the unrun cell stays blank
    assert len(ax.patches) == 1 and ax.patches[0].get_hatch() == "///"
    assert any("fell" in t.get_text() for t in ax.get_legend().get_texts())


@pytest.fixture()
def nnm_data():
    t = np.linspace(0, 2 * np.pi, 30)
    data = {}
    for mode, dom in ((1, "y"), (6, "roll")):
        energies = np.array([0.01, 0.02, 0.04])
        clouds = np.array([np.hstack([np.outer(np.cos(t), np.full(6, a)), np.outer(np.sin(t), np.full(6, a))])
                           for a in (0.001, 0.002, 0.003)])
        data[mode] = {"energies": energies, "periods": np.array([1.0, 0.99, 0.98]), "linear_period": 1.0,
                      "clouds": clouds, "x_eq": np.zeros(6), "dominant": dom,
                      "com": clouds[:, :, :3] + np.array([0.0, 0.0, 0.19]),
                      "singular_values": np.array([0.8, 0.1, 0.05, 0.03, 0.01, 0.01])}
    return data


def test_nnm_plots_have_units_and_energy_legends(nnm_data):
    check_labelled(plots.period_ratio(nnm_data, "standing"))
    for fig in (plots.phase_portraits(nnm_data, "standing"), plots.com_paths(nnm_data, "standing")):
        axes = check_labelled(fig)
        for ax in axes:
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            assert labels == ["E = 0.01 J", "E = 0.04 J"]
        assert any("energy" in a.get_ylabel() for a in fig.axes if a.get_label() == "<colorbar>")
    axes = check_labelled(plots.phase_portraits(nnm_data, "standing"))
    assert axes[0].get_xlabel() == "y - equilibrium [m]" and axes[1].get_ylabel() == "droll/dt [rad/s]"
    check_labelled(plots.singular_values(nnm_data, "standing"))
