"""The old name of vla.persist.checks: the same module object, so a test that patches one patches both."""

import sys

from vla.persist import checks

sys.modules[__name__] = checks
