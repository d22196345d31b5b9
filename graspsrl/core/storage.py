"""fsspec options of a storage URL, below every stage (the lock needs them, as do datasets).

See :mod:`graspsrl.datasets.store` for where they come from (``--storage-options``, then the
AWS environment variables); this module only reads them.
"""

from __future__ import annotations

import json
import os
from typing import Any

from graspsrl.errors import DatasetError

ENV_OPTIONS = "GRASPSRL_STORAGE_OPTIONS"
"""Environment variable holding the ``--storage-options`` JSON for this process tree."""


def storage_options(url: str) -> dict[str, Any]:
    """fsspec options for ``url``: ``--storage-options``, else the AWS endpoint variables."""
    options: dict[str, Any] = {}
    raw = os.environ.get(ENV_OPTIONS)
    if raw:
        try:
            options.update(json.loads(raw))
        except ValueError:
            raise DatasetError(f"{ENV_OPTIONS} is not a JSON object") from None
    if url.startswith(("s3://", "s3a://")):
        endpoint = os.environ.get("AWS_ENDPOINT_URL_S3") or os.environ.get("AWS_ENDPOINT_URL")
        if endpoint and "endpoint_url" not in options and "client_kwargs" not in options:
            options["endpoint_url"] = endpoint
    return options
