"""The study's figures (experiments/figures.py: figs. 6-10 and the success rates) keep every
legend outside the data (issue 22: "a legend outside the data").

The figures are those of a real ``--quick`` run of each study (button: figs. 6, 7, 8; box:
figs. 6, 9, 10; both: success_rates), made in this process: ``experiments.figures.save_figure``
is wrapped so that each figure is measured just before it is written (the scene render, which
needs OpenGL, is left out). After ``fig.canvas.draw()`` (constrained layout placed), each
legend's window extent must not intersect the window extent of any visible axes of its figure
(an axes' extent is its data area, the frame inside the tick labels), and must lie inside the
figure's own canvas (figures are saved without ``bbox_inches="tight"``, so a legend beyond the
canvas would be cut off in the PNG).
"""

from __future__ import annotations

import pytest

FIGURES = {
    "button": ("fig6_joint_angles", "fig7_stiffness", "fig8_position_force", "success_rates"),
    "box": ("fig6_joint_angles", "fig9_stiffness", "fig10_position_force", "success_rates"),
}
#: pixels of overlap tolerated (anti-aliasing of a frame drawn on the axes' edge)
SLACK_PX = 0.5


def _area(a, b) -> float:
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return w * h if w > SLACK_PX and h > SLACK_PX else 0.0


def measure(fig) -> dict:
    """Legends of ``fig`` (figure-level and per axes) and, for each, the visible axes whose
    data area it overlaps (px^2) and whether it leaves the canvas."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legends = list(fig.legends) + [a.get_legend() for a in fig.axes if a.get_legend()]
    canvas = fig.bbox
    out = []
    for leg in legends:
        lb = leg.get_window_extent(r)
        hits = [
            (i, a.get_title(loc="left") or a.get_title(), round(_area(lb, a.get_window_extent(r))))
            for i, a in enumerate(fig.axes)
            if a.get_visible() and _area(lb, a.get_window_extent(r)) > 0
        ]
        inside = (
            lb.x0 >= canvas.x0 - SLACK_PX
            and lb.y0 >= canvas.y0 - SLACK_PX
            and lb.x1 <= canvas.x1 + SLACK_PX
            and lb.y1 <= canvas.y1 + SLACK_PX
        )
        out.append({"n_entries": len(leg.get_texts()), "overlaps": hits, "inside": bool(inside)})
    return {"legends": out, "n_axes": sum(a.get_visible() for a in fig.axes)}


@pytest.fixture(scope="module", params=list(FIGURES))
def measured(request, tmp_path_factory):
    """{figure name: measure(fig)} of one study's --quick run (~10 s)."""
    import importlib

    from experiments import figures

    task = request.param
    module = importlib.import_module(
        {"button": "experiments.button_press", "box": "experiments.box_push"}[task]
    )
    found: dict[str, dict] = {}
    original = figures.save_figure

    def save_and_measure(fig, path, **kw):
        found[path.stem] = measure(fig)
        return original(fig, path, **kw)

    out = tmp_path_factory.mktemp(f"figures_{task}")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MPLBACKEND", "Agg")
        mp.setattr(figures, "save_figure", save_and_measure)
        mp.setattr(figures, "render_scene", lambda *a, **k: None)
        rc = module.main(["--quick", "--out", str(out), "--jobs", "1", "--no-compile-cache"])
    assert rc == 0
    return task, found, out


def test_every_study_figure_has_its_legends_outside_the_data(measured):
    task, found, out = measured
    assert set(FIGURES[task]) <= set(found), sorted(found)
    bad = []
    for name in FIGURES[task]:
        m = found[name]
        assert (out / f"{name}.png").stat().st_size > 10_000, name
        assert m["legends"], f"{name}: no legend"
        assert all(leg["n_entries"] >= 2 for leg in m["legends"]), (name, m)
        for leg in m["legends"]:
            if leg["overlaps"] or not leg["inside"]:
                bad.append((name, leg))
    assert not bad, bad


def test_the_measure_sees_a_legend_over_the_data():
    """The check itself: a legend inside an axes is an overlap, one right of it is not, one
    beyond the canvas is 'not inside'."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 3), layout="constrained")
    ax.plot([0, 1], [0, 1], label="a")
    ax.plot([0, 1], [1, 0], label="b")
    ax.legend(loc="center")
    (leg,) = measure(fig)["legends"]
    assert leg["overlaps"] and leg["overlaps"][0][0] == 0 and leg["inside"]
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    (leg,) = measure(fig)["legends"]
    assert not leg["overlaps"] and leg["inside"]
    ax.legend(loc="upper left", bbox_to_anchor=(3.0, 1.0))
    (leg,) = measure(fig)["legends"]
    assert not leg["inside"]
    plt.close(fig)
