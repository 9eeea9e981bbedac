# Skip capture..edge-filter: the hull is the object's exact cross-section with its true corners real
# (for checking the grasp criterion alone).
name: oracle
oracle: true
