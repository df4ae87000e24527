# ttvla_idl: types generated from ttvla.idl by fastddsgen (written by the idl owner).
