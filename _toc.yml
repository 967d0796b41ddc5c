# Table of contents of the navbook book (Jupyter Book 1.x, sphinx-external-toc format).
format: jb-book
root: chapters/index
parts:
  # Getting started is chapter 0 of the text: unnumbered, so that "chapter 1" in the
  # chapters' cross-references is Spatial relationships in the sidebar too.
  - caption: Start here
    chapters:
      - file: chapters/00_getting_started
  - caption: The book
    numbered: true
    chapters:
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
      - file: chapters/07_five_datasets
      - file: chapters/08_own_data
      - file: chapters/09_extending
  - caption: Exercises
    chapters:
      - file: chapters/exercises
      - file: chapters/instructors
  - caption: Appendices
    chapters:
      - file: chapters/a1_name_table
      - file: chapters/a2_errata
      - file: chapters/a3_quirks
