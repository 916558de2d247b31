"""Figures: maps of the world and of estimates, consistency, particles, variational fits, comparisons.

Every function draws on a given ``ax`` (or makes one) and returns it, so lessons compose
panels; maps use equal aspect and labelled axes in metres. Colours and markers come from one
table (:mod:`slamedu.plotting.style`), an estimator's colour from its registry entry.

- :mod:`~slamedu.plotting.maps`: the world, estimates with their ellipses, landmarks.
- :mod:`~slamedu.plotting.consistency`: NEES against its band, covariance images, standard deviations.
- :mod:`~slamedu.plotting.particles`: particle clouds, weights, ESS, ancestry.
- :mod:`~slamedu.plotting.variational`: ELBO curves, posterior samples, uncertainty comparisons.
- :mod:`~slamedu.plotting.comparison`: every estimate side by side, the scaling sweep.
- :mod:`~slamedu.plotting.graphs`: factor graphs (the chain of lesson 1, a SLAM run).
"""
from .comparison import plot_comparison, plot_scaling
from .consistency import correlation_matrix, plot_covariance_image, plot_nees, plot_position_std, state_labels
from .graphs import chain_graph, plot_factor_graph, slam_graph
from .maps import covariance_ellipse, finish_map, landmark_colors, plot_estimate, plot_landmarks, plot_world
from .particles import plot_accuracy_vs_particles, plot_ancestors, plot_ess, plot_particle_cloud, plot_weights
from .style import DEAD_RECKONING_COLOR, FAMILY_COLORS, PARTICLE_COLOR, TRUTH_COLOR, method_color, method_label
from .variational import plot_elbo, plot_posterior_samples, plot_std_ratio, plot_uncertainty_comparison

__all__ = [
    "DEAD_RECKONING_COLOR", "FAMILY_COLORS", "PARTICLE_COLOR", "TRUTH_COLOR", "correlation_matrix",
    "covariance_ellipse", "finish_map", "landmark_colors", "method_color", "method_label", "plot_accuracy_vs_particles",
    "chain_graph", "plot_ancestors", "plot_comparison", "plot_factor_graph", "slam_graph", "plot_covariance_image", "plot_elbo", "plot_ess", "plot_estimate",
    "plot_landmarks", "plot_nees", "plot_particle_cloud", "plot_position_std", "plot_posterior_samples",
    "plot_scaling", "plot_std_ratio", "plot_uncertainty_comparison", "plot_weights", "plot_world", "state_labels",
]
