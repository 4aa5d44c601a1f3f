"""Sensors: what a real system measures of the truth (the motion reference unit at the crane tip)."""

from ahc_env.sensors.mru import (
    MRU_PRESETS,
    MRUOutput,
    MRUParams,
    accelerometer_error,
    butterworth_highpass,
    heave_transfer,
    mru_measure,
    mru_params_from,
    noise_heave_variance,
)

__all__ = [
    "MRU_PRESETS", "MRUOutput", "MRUParams", "accelerometer_error", "butterworth_highpass",
    "heave_transfer", "mru_measure", "mru_params_from", "noise_heave_variance",
]
