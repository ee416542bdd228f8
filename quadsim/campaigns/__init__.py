"""Fault campaigns: thousands of flights over fault kinds, channels, magnitudes, onsets, vehicles, wind, noise,
controllers and seeds, scored with one set of metrics, resumable, local or on Ray; and the benchmark built on them.

:mod:`~quadsim.campaigns.spec` (campaign files, expanded to runs), :mod:`~quadsim.campaigns.controllers` (the
controllers compared), :mod:`~quadsim.campaigns.scoring` (one row per run), :mod:`~quadsim.campaigns.runner`
(chunks, backends, resume), :mod:`~quadsim.campaigns.results` (the files), :mod:`~quadsim.campaigns.report`
(Markdown and figures) and :mod:`~quadsim.campaigns.benchmark` (the fixed, versioned benchmark).
"""

from quadsim.campaigns.results import load_results
from quadsim.campaigns.runner import CampaignResult, run_campaign
from quadsim.campaigns.spec import CampaignSpec, Run, load_campaign, parse_campaign

__all__ = ["CampaignResult", "CampaignSpec", "Run", "load_campaign", "load_results", "parse_campaign", "run_campaign"]
