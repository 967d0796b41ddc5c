# Table of contents of the navbook book (Jupyter Book 1.x, sphinx-external-toc format).
format: jb-book
root: chapters/index
parts:
  # Getting started is unnumbered. The chapters refer to each other by {doc} links (the
  # title), never by number, so adding or moving a chapter cannot make a reference wrong.
  - caption: Start here
    chapters:
      - file: chapters/00_getting_started
  - caption: The book
    numbered: true
    chapters:
      - file: chapters/00b_bayes_filter
      - file: chapters/01a_kalman_to_ekf
      - file: chapters/01_spatial_relationships
      - file: chapters/02_odometry
      - file: chapters/03_beacons
      - file: chapters/04_lines
      - file: chapters/04b_localization
      - file: chapters/05_data_association
      - file: chapters/05b_known_correspondences
      - file: chapters/06_ekf_slam
      - file: chapters/06b_consistency
      - file: chapters/06c_feature_management
      - file: chapters/07_five_datasets
      - file: chapters/08_own_data
      - file: chapters/09_extending
      - file: chapters/11_graph_fastslam
  - caption: Exercises
    chapters:
      - file: chapters/exercises
        sections:
          # the statement notebooks, rendered but not executed (execute.exclude_patterns)
          - file: exercises/ex01_geometry
          - file: exercises/ex02_odometry
          - file: exercises/ex03_fitline
          - file: exercises/ex04_beacons
          - file: exercises/ex05_gating
          - file: exercises/ex06_augment
          - file: exercises/ex07_update
          - file: exercises/ex08_localization
          - file: exercises/ex09_line_model
          - file: exercises/ex10_nees
          - file: exercises/ex11_tuning
      - file: chapters/projects
      - file: chapters/instructors
  - caption: Appendices
    chapters:
      - file: chapters/a1_name_table
      - file: chapters/a2_errata
      - file: chapters/a3_quirks
      - file: chapters/notation
      - file: chapters/glossary
      - file: chapters/bibliography
      - file: chapters/further_reading
