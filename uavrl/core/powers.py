"""Transmit powers of the evaluation assumptions, and the radio payload's power draw.

The paper gives every transmitter P_t = 4 kW (66 dBm). 3GPP's system-level evaluation
assumptions (TR 36.814 v9.2.0, Annex A.2.1) put a macro base station at 46 dBm over a 10 MHz
carrier (Table A.2.1.1-1; 43 dBm over 1.25 or 5 MHz) and a picocell at 24 or 30 dBm over 10 MHz
(Table A.2.1.1.2-3): a UAV base station is a small cell, so the ``realistic-power`` preset takes
30 dBm for a UAV and 46 dBm for a TBS. The simulator puts each transmitter's whole power into
its band ``channel.bandwidth_hz`` (the paper's 180 kHz, one resource block); interference-limited
links depend only on the ratio of the powers (16 dB here), and the noise term is 17.4 dB
smaller than a 10 MHz carrier's power spectral density would give (noted in docs/fidelity.md).

The radio payload's power from the mains is the EARTH model's linear load curve (Auer et al.,
"How much energy is needed to run a wireless network?", IEEE Wireless Commun. 18(5), 2011,
Table 2): P_in = P_0 + Delta_p P_out per transceiver, with its picocell constants
P_0 = 6.8 W, Delta_p = 4.0 (its pico class is rated up to 0.13 W; at 1 W this is an
extrapolation of the slope, documented as such).
"""

from __future__ import annotations

import math

MACRO_TBS_DBM = 46.0
"""A macro base station's transmit power, TR 36.814 Table A.2.1.1-1 (10 MHz carrier) (dBm)."""
SMALL_CELL_UAV_DBM = 30.0
"""A picocell's transmit power, TR 36.814 Table A.2.1.1.2-3 (10 MHz; 24 dBm the other value) (dBm)."""
EARTH_PICO_P0_W = 6.8
"""EARTH power model, picocell: the load-independent power P_0 (W)."""
EARTH_PICO_DELTA_P = 4.0
"""EARTH power model, picocell: the slope Delta_p of the load-dependent power (W per W radiated)."""


def dbm_to_w(power_dbm: float) -> float:
    """10^((P - 30) / 10) (W)."""
    return 10.0 ** ((power_dbm - 30.0) / 10.0)


def payload_power_w(
    tx_power_w: float, p0_w: float = EARTH_PICO_P0_W, delta_p: float = EARTH_PICO_DELTA_P
) -> float:
    """The radio payload's input power P_0 + Delta_p P_out (W) at radiated power ``tx_power_w`` (W)."""
    if not (math.isfinite(tx_power_w) and tx_power_w >= 0.0):
        raise ValueError(f"tx_power_w = {tx_power_w!r}; allowed: >= 0 W")
    return p0_w + delta_p * tx_power_w


def realistic_power_overrides() -> dict[str, float]:
    """Config overrides of the ``realistic-power`` preset: the TBS at 46 dBm, the UAV at 30 dBm,
    the UAV's radio payload drawing the EARTH model's power at its output (``earth_pico``: it
    follows ``uav.tx_power_w`` if that is changed; ``comm_power_w`` is set to the same value)."""
    uav_w = dbm_to_w(SMALL_CELL_UAV_DBM)
    return {
        "tbs.tx_power_w": dbm_to_w(MACRO_TBS_DBM),
        "uav.tx_power_w": uav_w,
        "energy.comm_power_w": payload_power_w(uav_w),
        "energy.comm_power_model": "earth_pico",
    }
