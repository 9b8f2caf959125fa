"""Tests of vbikit.comfort: ISO 2631-1 W_k weighting (analogue and digital)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from vbikit.comfort import WK_PARAMETERS, weighted_acceleration, weighted_rms, wk_filter, wk_response
from vbikit.errors import ParameterError

# ISO 2631-1:1997, Table 3 (principal frequency weightings in one-third
# octaves), column W_k, factors x 1000, at the nominal band centre
# frequencies 0.1 .. 400 Hz. Transcribed from the standard; cross-checked:
# every entry equals the Annex A formula evaluated at the nominal frequency,
# rounded to three significant figures (max difference 0.025 dB).
WK_TABLE_3 = {
    0.1: 31.2, 0.125: 48.6, 0.16: 79.0, 0.2: 121.0, 0.25: 182.0, 0.315: 263.0,
    0.4: 352.0, 0.5: 418.0, 0.63: 459.0, 0.8: 477.0, 1.0: 482.0, 1.25: 484.0,
    1.6: 494.0, 2.0: 531.0, 2.5: 631.0, 3.15: 804.0, 4.0: 967.0, 5.0: 1039.0,
    6.3: 1054.0, 8.0: 1036.0, 10.0: 988.0, 12.5: 902.0, 16.0: 768.0, 20.0: 636.0,
    25.0: 513.0, 31.5: 405.0, 40.0: 314.0, 50.0: 246.0, 63.0: 186.0, 80.0: 132.0,
    100.0: 88.7, 125.0: 54.0, 160.0: 28.5, 200.0: 15.2, 250.0: 7.90, 315.0: 3.98,
    400.0: 1.95,
}  # fmt: skip

F_ALL = np.array(list(WK_TABLE_3))
W_ALL = np.array(list(WK_TABLE_3.values())) / 1000.0
BAND = (F_ALL >= 0.5) & (F_ALL <= 80.0)  # 0.5 .. 80 Hz, 23 bands


def _db(ratio):
    return 20.0 * np.log10(ratio)


def test_parameters_are_iso_table_a1():
    assert WK_PARAMETERS == {
        "f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "Q4": 0.63,
        "f5": 2.37, "Q5": 0.91, "f6": 3.35, "Q6": 0.91,
    }  # fmt: skip


def test_analog_wk_matches_iso_table():
    h = np.abs(wk_response(F_ALL))
    # 0.5 .. 80 Hz as asked (0.5 dB), and the whole table 0.1 .. 400 Hz to the
    # three-figure rounding of the table (measured max 0.025 dB)
    assert np.max(np.abs(_db(h[BAND] / W_ALL[BAND]))) < 0.5
    assert np.max(np.abs(_db(h / W_ALL))) < 0.05


def test_analog_wk_limits():
    # W_k -> 0 at DC (high-pass), ~ (w5/w6)^2 plateau near 1 Hz, ~ 1 at 4-10 Hz
    assert abs(wk_response(0.0)) == 0.0
    assert abs(wk_response(1e-3)) < 1e-5
    assert abs(wk_response(1.0)) == pytest.approx(0.482, abs=0.001)
    # far above 100 Hz: H_l ~ (w2/p)^2, H_t ~ w4^2/(w3 p): overall slope -3 (x1/8 per octave)
    r = abs(wk_response(8000.0)) / abs(wk_response(4000.0))
    assert r == pytest.approx(1 / 8, rel=0.01)


@pytest.mark.parametrize("fs, tol_db", [(2000.0, 0.5), (1000.0, 0.5)])
def test_digital_wk_matches_iso_table(fs, tol_db):
    sos = wk_filter(fs)
    assert sos.shape == (4, 6)
    _, h = scipy.signal.sosfreqz(sos, worN=F_ALL[BAND], fs=fs)
    dev = np.abs(_db(np.abs(h) / W_ALL[BAND]))
    # measured max deviation: 0.018 dB at 2000 Hz, 0.098 dB at 1000 Hz
    assert np.max(dev) < tol_db
    # and close to the analogue filter it discretises
    dev_analog = np.abs(_db(np.abs(h) / np.abs(wk_response(F_ALL[BAND]))))
    assert np.max(dev_analog) < (0.05 if fs == 2000.0 else 0.2)


def test_digital_filter_is_stable_and_prewarped_corners_exact():
    fs = 2000.0
    sos = wk_filter(fs)
    _, p, _ = scipy.signal.sos2zpk(sos)
    assert np.all(np.abs(p) < 1.0)
    # prewarping puts each section's corner exactly where the analogue one is:
    # the high-pass section is -3.01 dB at 0.4 Hz and the low-pass at 100 Hz
    _, h_hp = scipy.signal.sosfreqz(sos[:1], worN=[0.4], fs=fs)
    _, h_lp = scipy.signal.sosfreqz(sos[1:2], worN=[100.0], fs=fs)
    assert abs(h_hp[0]) == pytest.approx(1 / np.sqrt(2), rel=1e-9)
    assert abs(h_lp[0]) == pytest.approx(1 / np.sqrt(2), rel=1e-9)


def test_low_sampling_rate_rule():
    # fs <= 200 Hz: the 100 Hz band limit cannot sit below Nyquist -> dropped
    assert wk_filter(201.0).shape == (4, 6)
    assert wk_filter(200.0).shape == (3, 6)
    _, h = scipy.signal.sosfreqz(wk_filter(200.0), worN=[1.0, 4.0, 8.0], fs=200.0)
    np.testing.assert_allclose(np.abs(h), np.abs(wk_response([1.0, 4.0, 8.0])), rtol=0.02)
    with pytest.raises(ParameterError, match=r"fs = 25.0 must be .* > 25 Hz"):
        wk_filter(25.0)
    with pytest.raises(ParameterError, match="fs"):
        wk_filter(float("nan"))


def test_weighted_rms_of_sine_is_gain_over_sqrt2():
    fs = 1000.0
    t = np.arange(0.0, 30.0, 1.0 / fs)
    a = np.sin(2 * np.pi * 4.0 * t)
    expected = abs(wk_response(4.0)) / np.sqrt(2.0)  # 0.967 / sqrt(2)
    assert float(weighted_rms(a, fs)) == pytest.approx(expected, rel=0.01)
    # batch along either axis, linear in amplitude
    amps = np.array([1.0, 2.0, 0.5])
    batch = amps[:, None] * a
    np.testing.assert_allclose(weighted_rms(batch, fs), amps * float(weighted_rms(a, fs)), rtol=1e-12)
    np.testing.assert_allclose(weighted_rms(batch.T, fs, axis=0), weighted_rms(batch, fs), rtol=1e-12)
    aw = weighted_acceleration(batch, fs)
    assert aw.shape == batch.shape
    # steady state: amplitude |W_k(4 Hz)| after the 0.4 Hz high-pass settles
    assert np.max(np.abs(aw[0, -2000:])) == pytest.approx(abs(wk_response(4.0)), rel=1e-3)


def test_weighted_rms_8hz_and_30hz():
    fs = 2000.0
    t = np.arange(0.0, 20.0, 1.0 / fs)
    for f in (8.0, 31.5):
        a = 3.0 * np.sin(2 * np.pi * f * t + 0.4)
        assert float(weighted_rms(a, fs)) == pytest.approx(3.0 * WK_TABLE_3[f] / 1000 / np.sqrt(2), rel=0.01)


def test_signal_validation():
    with pytest.raises(ParameterError, match="NaN or inf"):
        weighted_rms(np.array([0.0, np.nan, 1.0]), 1000.0)
    with pytest.raises(ParameterError, match="axis = 2"):
        weighted_rms(np.zeros((3, 4)), 1000.0, axis=2)
    with pytest.raises(ParameterError, match="scalar"):
        weighted_acceleration(1.0, 1000.0)
    with pytest.raises(ParameterError, match="fs = -1"):
        weighted_rms(np.zeros(10), -1.0)
