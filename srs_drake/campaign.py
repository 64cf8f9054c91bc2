"""Public import path of campaigns; they live in srs_drake.tools.campaign."""

from srs_drake.tools.campaign import (  # noqa: F401
    CampaignConfig,
    load_campaign,
    resolve_campaign_path,
    run_campaign,
    sample_run,
    summarize,
    wilson_interval,
)
