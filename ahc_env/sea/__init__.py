"""Signal generation: wave spectra, random-phase wave synthesis, band-limited noise, records."""

from ahc_env.sea.noise import PAPER_DISTURBANCE, PAPER_NOISE, FlatBand
from ahc_env.sea.record import SampledSignal
from ahc_env.sea.spectra import SEA_STATES, SeaState, jonswap, pierson_moskowitz, sea_state_from
from ahc_env.sea.spreading import cos2s_density, direction_bins, draw_directions
from ahc_env.sea.waves import WaveComponents, draw_components, synthesize_elevation

__all__ = [
    "PAPER_DISTURBANCE", "PAPER_NOISE", "SEA_STATES", "FlatBand", "SampledSignal", "SeaState",
    "WaveComponents", "cos2s_density", "direction_bins", "draw_components", "draw_directions", "jonswap", "pierson_moskowitz", "sea_state_from",
    "synthesize_elevation",
]
