"""mission — MAVSDK v4 mission scripts (circle path following with a motor failure) and scoring.
Imports neither sitl_plant nor companion."""
