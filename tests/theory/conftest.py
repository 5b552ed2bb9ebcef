"""theory tests derive afresh: the on-disk cache of the symbolic derivations is off here
(its round trip has a test of its own, with a private cache folder)."""

import os

os.environ["BRIDGESTAT_NO_CACHE"] = "1"
