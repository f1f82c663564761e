"""MEKF update status is an enum with a detail string, equal to the former strings."""
import numpy as np

from attopt.estimation.mekf import MEKF, MEKFConfig, UpdateStatus


def _filter():
    return MEKF(MEKFConfig(1e-5, 1e-8, sigma0_att_rad=1e-4), [0, 0, 0, 1.0])


def test_update_status_members_and_details():
    f = _filter()
    r = f.update_vector(None, [1.0, 0, 0], 1e-3)
    assert r.status is UpdateStatus.MISSING and r.status == "missing" and not r.accepted
    assert r.detail == "missing: no vector (None)"
    r = f.update_vector([np.nan, 0, 0], [1.0, 0, 0], 1e-3)
    assert r.status is UpdateStatus.MISSING and "NaN" in r.detail
    r = f.update_vector([1.0, 0, 0], [1.0, 0, 0], 1e-3)   # consistent with the prior
    assert r.status is UpdateStatus.ACCEPTED and r.accepted and r.detail.startswith("accepted")
    # a direction 90 deg off the prediction with a 1e-4 rad prior is gated out
    r = f.update_vector([0, 0, 1.0], [0, 1.0, 0], 1e-3)
    assert r.status is UpdateStatus.REJECTED and r.status == "rejected"
    assert r.detail.startswith("gated out: NIS") and r.nis > 1e3
    # StrEnum members hash like their strings: tables keyed by the former strings still work
    assert {"missing": 0, "accepted": 1, "rejected": 2, "reset": 3}[UpdateStatus.RESET] == 3
