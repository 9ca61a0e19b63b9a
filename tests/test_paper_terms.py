"""The paper on its own terms: its HB (no bias term), its windows (observability.paper_rows)."""

import math

import numpy as np
import pandas as pd
import pytest

from obsstudy.learn import observability as O
from obsstudy.physics.simulate import simulate_batch

FORCES = np.array([0.3, 1.0, 3.0, 10.0])


@pytest.mark.parametrize("mid", ["cubic_hardening", "clearance", "saturation", "coulomb_friction"])
def test_paper_hb_equals_hb_for_a_symmetric_law(mid):
    a = simulate_batch(mid, [{}], FORCES, "hb")
    b = simulate_batch(mid, [{}], FORCES, "hb_paper")
    assert set(b["method"]) == {"hb_paper"}
    pd.testing.assert_frame_equal(
        a[["u_amp", "f_res", "u_mean", "status"]], b[["u_amp", "f_res", "u_mean", "status"]], rtol=0, atol=0
    )


def test_paper_hb_of_the_bilinear_spring_is_its_mean_stiffness():
    """Without the bias term the first harmonic of k1 u (u > 0), k2 u (u < 0) is
    (k1 + k2) / 2 u: phase resonance at sqrt((k1 + k2) / (2 m)) / (2 pi) for every force."""
    d = simulate_batch("bilinear", [{}], FORCES, "hb_paper")
    f = math.sqrt((9000.0 + 6000.0) / (2 * 1.5)) / (2 * math.pi)
    np.testing.assert_allclose(d["f_res"], f, rtol=1e-9)
    assert (d["u_mean"] == 0).all()
    # with the bias term the mean offset shifts the resonance (the extension of record)
    e = simulate_batch("bilinear", [{}], FORCES, "hb")
    assert (e["u_mean"].abs() > 0).all() and abs(e["f_res"].iloc[0] / f - 1) > 1e-3


def test_paper_hb_of_the_offcenter_clearance_has_no_offset():
    a = simulate_batch("offcenter_clearance", [{}], FORCES, "hb")
    b = simulate_batch("offcenter_clearance", [{}], FORCES, "hb_paper")
    assert (b["u_mean"] == 0).all() and (a["u_mean"].abs() > 0).all()
    assert np.abs(a["u_amp"].to_numpy() / b["u_amp"].to_numpy() - 1).max() > 0.01


def _table(model_verdicts, method="hb"):
    return pd.DataFrame(
        [
            dict(
                method=method,
                model=m,
                verdict=v,
                recall=r,
                recall_lo=r / 2,
                recall_hi=1.0,
                recall_n=9,
                detect_power=1.0,
                n_seeds_possible=5 if v == "possible" else 0,
                n_seeds=5,
                verdict_flips=False,
                equivalence_class=m,
                indistinguishable_from="",
                verdict_class=v,
            )
            for m, (v, r) in model_verdicts.items()
        ]
    )


def test_each_paper_row_is_read_at_its_window(tmp_path):
    paper = tmp_path / "paper.csv"
    paper.write_text(
        "model,paper_verdict,paper_row,note,window\n"
        "coulomb_friction,possible,Coulomb,low forces,onset\n"
        "coulomb_friction,not possible,Coulomb,high forces,strong\n"
        "cubic_hardening,possible,Cubic,,all\n"
        "clearance,possible,Clearance,,weak\n"
    )
    tables = {
        "all": _table({"coulomb_friction": ("not possible", 0.5), "cubic_hardening": ("possible", 0.9)}),
        "onset": _table({"coulomb_friction": ("possible", 0.95), "cubic_hardening": ("possible", 0.9)}),
        "strong": _table({"coulomb_friction": ("possible", 0.9), "cubic_hardening": ("possible", 0.9)}),
    }
    singles = {"onset": _table({"coulomb_friction": ("possible", 0.97)})}
    r = O.paper_rows(tables, paper, singles)
    assert list(r["window"]) == ["onset", "strong", "all", "weak"]
    assert list(r["verdict"]) == ["possible", "possible", "possible", O.NOT_MEASURED]
    assert r["agreement"].tolist()[:3] == [True, False, True] and pd.isna(r["agreement"].iloc[3])
    assert r["recall"].iloc[0] == 0.95 and r["recall_singles"].iloc[0] == 0.97
    assert r["agreement_singles"].iloc[0] and pd.isna(r["agreement_singles"].iloc[1])
    # the pooled table keeps one verdict per model: the first row's
    p = O.read_paper(paper)
    assert p.set_index("model").loc["coulomb_friction", "paper_verdict"] == "possible" and len(p) == 3
