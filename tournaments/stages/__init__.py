"""The stages of a tournament (:mod:`tournaments.pipeline` runs them in order).

* :mod:`tournaments.stages.common`: the folder's file names, the seed tags, atomic JSON files,
  the stage log, and the tournament's tracks;
* :mod:`tournaments.stages.evolution`: the generalist and the specialists;
* :mod:`tournaments.stages.evaluation`: every driver on every track, and the claims;
* :mod:`tournaments.stages.races`: qualifying and heats per track, replays, the standings.

This module imports nothing, so that the command line can name the stages without loading
them.
"""

#: The stages, in order.
STAGES = ("generalist", "specialists", "evaluation", "races", "standings", "report")
