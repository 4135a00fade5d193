"""LeRobot policy plugin for graftbench: importing it registers the policy type "graftbench".

lerobot-train, lerobot-eval and lerobot-record import it through
`register_third_party_plugins`; `lerobot.policies.factory.get_policy_class("graftbench")` then
returns `GraftbenchPolicy`, whose `from_pretrained(folder)` loads a cell that `graftbench export`
wrote under `policies/<cell id>/` (config.json + model.safetensors, lerobot's own format).
"""

from .configuration_graftbench import GraftbenchConfig
from .modeling_graftbench import GraftbenchPolicy

__all__ = ["GraftbenchConfig", "GraftbenchPolicy"]
