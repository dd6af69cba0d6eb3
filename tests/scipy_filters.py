"""Reference values for tests/filter.rs from scipy.signal.

Reads a JSON spec on stdin: Butterworth designs, Savitzky-Golay windows and one
signal; prints scipy's sections, weights and the filtered signal as JSON.
"""
import json
import sys

import numpy as np
from scipy import signal

spec = json.load(sys.stdin)
out = {"butter": [], "savgol": [], "sosfilt": None}
for order, cutoff, rate in spec["butter"]:
    sos = signal.butter(order, cutoff, fs=rate, output="sos")
    out["butter"].append([[r[0], r[1], r[2], r[4], r[5]] for r in sos.tolist()])
for half in spec["savgol"]:
    n = 2 * half + 1
    out["savgol"].append([signal.savgol_coeffs(n, 2, deriv=d, use="dot").tolist() for d in range(3)])
order, cutoff, rate = spec["sosfilt"]["design"]
x = np.array(spec["sosfilt"]["x"])
sos = signal.butter(order, cutoff, fs=rate, output="sos")
zi = signal.sosfilt_zi(sos) * x[0]
y, _ = signal.sosfilt(sos, x, zi=zi)
out["sosfilt"] = y.tolist()
out["sosfiltfilt"] = signal.sosfiltfilt(sos, x, padtype=None).tolist()
print(json.dumps(out))
