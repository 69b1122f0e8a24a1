"""The 2D point-cloud study: flow matching, OT coupling, reflow, MeanFlow and our one-step OT generator."""
