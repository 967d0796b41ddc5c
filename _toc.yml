# Table of contents of the navbook book (Jupyter Book 1.x, sphinx-external-toc format).
format: jb-book
root: chapters/index
parts:
  - caption: The book
    numbered: true
    chapters:
      - file: chapters/00_getting_started
      - file: chapters/01_spatial_relationships
      - file: chapters/02_odometry
      - file: chapters/03_beacons
      - file: chapters/04_lines
      - file: chapters/05_data_association
      - file: chapters/06_ekf_slam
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
