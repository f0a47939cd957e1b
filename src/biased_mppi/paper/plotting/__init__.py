"""The experiments' figures (the reports draw them): box plots of a campaign, the pendulum's influence figure,
the vessels' and the canal's, the thrown box's Fig. 8."""
