"""Tests of hsmmgmr.io: demonstrations from ROS bags and XDF sessions."""
