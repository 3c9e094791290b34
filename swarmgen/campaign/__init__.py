"""Campaigns: many runs (scene x flight x render settings) from one campaign file,
each an ordinary swarmgen dataset under ``OUT/runs/<run-id>/``, rendered by an executor
(local processes or Ray).

Reading side (no Ray, no torch imported)::

    from swarmgen.campaign import load_runs
    runs = load_runs("data/camp")      # list[Run] in the campaign manifest's order
    runs[0].id, runs[0].path, runs[0].params, runs[0].complete

Making one: :func:`load_campaign` (the YAML file, validated), :func:`plan_text`,
:func:`run_campaign`, :func:`status_text`.  See docs/campaigns.md.
"""

from .ids import run_id, run_seed
from .manifest import CAMPAIGN_MANIFEST, CampaignError, Run, load_runs, read_campaign_manifest
from .plan import plan_text
from .run import CampaignSummary, run_campaign
from .spec import CampaignSpec, RunSpec, campaign_from_dict, load_campaign
from .status import status_text

__all__ = ["CAMPAIGN_MANIFEST", "CampaignError", "CampaignSpec", "CampaignSummary", "Run", "RunSpec",
           "campaign_from_dict", "load_campaign", "load_runs", "plan_text", "read_campaign_manifest",
           "run_campaign", "run_id", "run_seed", "status_text"]
