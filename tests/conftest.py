"""Suite-wide settings.

Property tests are derandomized by default so that CI is reproducible; explore with
``HYPOTHESIS_PROFILE=explore pytest ...`` (random seeds), which found the edge cases that the
explicit examples in the tests now pin.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("default", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
