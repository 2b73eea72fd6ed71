"""Tests of the stage views, one module per view in stages/views/."""
