"""The monitor mask pipeline: blue/black pairs -> object, instance and part labels, and opacity mattes."""
