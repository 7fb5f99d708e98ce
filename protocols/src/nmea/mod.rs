//! NMEA 0183 time and position sentences: ZDA and RMC (a time), GGA (a geodetic position, the
//! reference for a measured deflection of the vertical); checksum mandatory.
//!
//! Hand-written rather than the `nmea` crate: nmea 0.8 parses both sentences, but its time
//! parser (`sentences/utils.rs` `parse_hms`) rejects seconds ≥ 60, so a receiver's leap second
//! `235960` would be lost, and it builds the time into chrono types this crate has no other
//! use for. Only the time fields are read here; the rest of RMC is skipped.
//!
//! `$--ZDA,hhmmss.ss,dd,mm,yyyy,zh,zm*hh` and `$--RMC,hhmmss.ss,A,lat,N,lon,E,sog,cog,ddmmyy,
//! magvar,E[,mode]*hh`; the checksum is the XOR of every character between `$` and `*`. RMC's
//! two-digit year is read as 1980–2079 (GPS began in 1980). `$--GGA,hhmmss.ss,ddmm.mm,N,
//! dddmm.mm,E,q,nn,hdop,alt,M,sep,M,age,station*hh`: latitude, longitude, fix quality (0: no
//! fix, counted `not_available`), satellites, HDOP, altitude above the geoid and the geoid's
//! separation above the ellipsoid.
//!
//! `$--XDR,type,value,unit,id,…*hh` (one quadruple per transducer: C temperature in C, P
//! pressure in B bar, H hPa, P Pa, I inHg or M mmHg, H humidity in P percent; other types
//! skipped) and `$--MDA,inHg,I,bar,B,Tair,C,Twater,C,RH,…*hh`: the air, in °C, hPa and percent
//! ([`crate::Air`]), XDR's transducer ids kept.

mod decode;
mod encode;
mod frame;

pub use decode::{NmeaDecoder, MAX_LINE};
pub use encode::{encode, encode_gga, encode_mda, encode_xdr, PressureUnit};
pub use frame::{checksum, AirKind, AirSentence, Gga, Sentence, SentenceKind, TimeSentence};
