"""Process-level test fixture for orthoglide_ros (our small stand-in for launch_testing)."""
