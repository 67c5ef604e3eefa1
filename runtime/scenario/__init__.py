"""What a run is asked to do: scenario files, references, waypoint paths, feasibility."""
