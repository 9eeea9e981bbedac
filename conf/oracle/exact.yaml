# pipeline=oracle's first stage: the object's exact cross-section with its true corners real.
defaults:
  - exact_schema
