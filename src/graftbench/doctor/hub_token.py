"""The doctor's token check: whether huggingface_hub has a token where the profile must download a
gated repository (the lock's `gated` entries, or pi0.5's tokenizer before a lock exists).
"""

from __future__ import annotations

import os

from .. import lock
from .check import Check
from .disk import KNOWN_GATED, Downloads


def token_check(ws, dl: Downloads) -> Check:
    """Whether huggingface_hub has a token, when the profile must download a gated repository.
    get_token reads HF_TOKEN, then the token `hf auth login` saved; it reaches the network only
    when HF_OIDC_RESOURCE asks for a CI token exchange, or to refresh an expiring OAuth token."""
    from huggingface_hub import constants, get_token

    try:
        token = get_token()
    except Exception as exc:  # an OIDC exchange that failed (huggingface_hub raises rather than guess)
        return Check(
            "hub token",
            "fail",
            f"huggingface_hub could not get a token ({type(exc).__name__}: {exc})",
            "unset HF_OIDC_RESOURCE, or set HF_TOKEN",
        )
    env = (
        "HF_TOKEN"
        if os.environ.get("HF_TOKEN")
        else "HUGGING_FACE_HUB_TOKEN"
        if os.environ.get("HUGGING_FACE_HUB_TOKEN")
        else ""
    )
    source = env or (
        "an OIDC exchange (HF_OIDC_RESOURCE)"
        if os.environ.get("HF_OIDC_RESOURCE")
        else f"saved in {constants.HF_TOKEN_PATH}"
    )
    if token and constants.HF_HUB_DISABLE_IMPLICIT_TOKEN:
        return Check(
            "hub token",
            "fail",
            f"set ({source}), but HF_HUB_DISABLE_IMPLICIT_TOKEN keeps huggingface_hub from sending it",
            "unset HF_HUB_DISABLE_IMPLICIT_TOKEN",
        )
    if token:
        return Check("hub token", "ok", f"set ({source})")
    absent = f"not set (no HF_TOKEN, and no token saved in {constants.HF_TOKEN_PATH})"
    if not lock.remote_inputs(ws.profile.typed):
        return Check("hub token", "ok", f"{absent}; not needed: no remote inputs")
    if dl.locked and not dl.repos_missing:
        return Check("hub token", "ok", f"{absent}; not needed: every locked file is in the hub cache")
    gated = dl.gated_missing if dl.locked else [r for r in KNOWN_GATED if _may_read(ws, r)]
    if not gated:
        return Check(
            "hub token", "ok", f"{absent}; no gated repository to download (a token raises the hub's rate limits)"
        )
    return Check(
        "hub token",
        "fail",
        f"{absent}; {', '.join(gated)} {'is' if len(gated) == 1 else 'are'} gated",
        f"accept the licence at https://huggingface.co/{gated[0]} with your account, then `hf auth login` "
        "(or export HF_TOKEN=<a read token>)",
    )


def _may_read(ws, repo_id: str) -> bool:
    """Before the lock exists: whether the profile would read a known gated repository (pi0.5's
    tokenizer, loaded by any pi0.5 checkpoint from the hub)."""
    return repo_id == lock.PI05_TOKENIZER and any(
        n == "pi05" and cfg.get("variant") != "tiny" for n, cfg in ws.profile.get("backbones").items()
    )
