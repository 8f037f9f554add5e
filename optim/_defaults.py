"""The mission design's defaults (`MissionProblem`, `design`, `diffwheel design`): the
objectives a user chooses from, and the settings for a soil known within a range. A
module of constants, so that the command line states them without importing the
optimiser."""

MISSION_OBJECTIVES = ("energy", "slope", "mass", "chi")
MISSION_SAMPLES = 64        # soil samples of the sample-average approximation
MISSION_CONFIDENCE = 0.9    # probability with which each constraint must hold
MISSION_STARTS = 8          # starts run together
