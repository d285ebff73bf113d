"""The block library as a catalog to browse (:mod:`.catalog`) and its command
(``cpgblocks blocks``, :mod:`.cli`)."""
