"""Fields, fleets and parameter files shipped with missionkit (installed as missionkit.missions)."""
