"""FocusDrive for Python: NAVSIM's PDM scorer, the W3DA gaze metrics, the NAVSIM converter and a GRPO reward.

Modules:
    focusdrive.pdm      PDMS (NAVSIM v1.1) and EPDMS (v2) exact to the upstream scorers, 2-3 orders of magnitude faster;
                        trajectories carry their sampling (interval, horizon; NAVSIM's 8 poses at 0.5 s by default)
    focusdrive.metrics  KLdiv, CC, SIM, NSS, AUC-Judd, AUC-Borji exactly as the W3DA benchmark code (LLada)
    focusdrive.navsim   our PDM scene from NAVSIM's own objects, the exporter, and a PDMS / EPDMS reward for TRL's GRPO
    focusdrive.format   the FocusDrive answer parser the reward uses
    focusdrive.torch    the PaDT heads of an exported model in PyTorch (needs torch; not imported here)

Conventions: a missing number (EC without a previous frame, a failed row's columns, a gaze metric the reference
skips) is NaN in every return; ``None`` only stands for an absent object. Bad values raise ``ValueError``, wrong
types ``TypeError`` naming the argument and the type expected, unreadable files ``OSError``.

The numbers come from the project's Rust crates (focusdrive-pdm, focusdrive-metrics, focusdrive-format);
long calls release the GIL. The package page is ``crates/python/README.md``.
"""

from ._focusdrive import __version__

__all__ = ["__version__"]
