import pytest

from lensprint.plugin.registry.names import (
    CameraName,
    normalise_camera,
    normalise_maker,
    parse_camera_argument,
    same_camera,
)

# EXIF (Make, Model) spellings copied from the development corpus's manifest.csv with
# the display name a reader expects.
CORPUS_SPELLINGS = [
    ("CASIO", "QV-3000EX", "Casio QV-3000EX"),
    ("CASIO COMPUTER CO.,LTD", "EX-Z3", "Casio EX-Z3"),
    ("CASIO COMPUTER CO.,LTD.", "EX-M2", "Casio EX-M2"),
    ("Canon", "Canon PowerShot G2", "Canon PowerShot G2"),
    ("Canon", "Canon EOS-1D Mark III", "Canon EOS-1D Mark III"),
    ("EASTMAN KODAK COMPANY", "KODAK DX4900 ZOOM DIGITAL CAMERA",
     "Kodak DX4900 ZOOM DIGITAL CAMERA"),
    ("Eastman Kodak Company", "DC210 Zoom (V05.00)", "Kodak DC210 Zoom (V05.00)"),
    ("FUJI PHOTO FILM CO., LTD.", "SP-2500", "Fujifilm SP-2500"),
    ("FUJIFILM", "FinePix E500", "Fujifilm FinePix E500"),
    ("KONICA MINOLTA", "DiMAGE Z3", "Konica Minolta DiMAGE Z3"),
    ("Minolta Co., Ltd.", "DiMAGE 7i", "Minolta DiMAGE 7i"),
    ("NIKON", "E950", "Nikon E950"),
    ("NIKON CORPORATION", "NIKON D300", "Nikon D300"),
    ("OLYMPUS CORPORATION", "E-1", "Olympus E-1"),
    ("OLYMPUS IMAGING CORP.", "E-420", "Olympus E-420"),
    ("OLYMPUS OPTICAL CO.,LTD", "C2040Z", "Olympus C2040Z"),
    ("PENTAX Corporation", "PENTAX Optio S4", "Pentax Optio S4"),
    ("RICOH", "Caplio RR1", "Ricoh Caplio RR1"),
    ("SAMSUNG", "NX1000", "Samsung NX1000"),
    ("samsung", "SM-G930F", "Samsung SM-G930F"),
    ("SANYO Electric Co.,Ltd.", "VPC-MZ3", "Sanyo VPC-MZ3"),
    ("SIGMA", "SIGMA SD10", "Sigma SD10"),
    ("SONY", "DSC-F828", "Sony DSC-F828"),
    ("Samsung Techwin", "<Digimax i50 MP3, Samsung #1 MP3>",
     "Samsung <Digimax i50 MP3, Samsung #1 MP3>"),
    ("Jolla", "Jolla", "Jolla Jolla"),
    ("Nintendo", "Nintendo 3DS", "Nintendo 3DS"),
]


@pytest.mark.parametrize(("make", "model", "display"), CORPUS_SPELLINGS)
def test_normalise_camera_corpus_spellings(make, model, display):
    assert normalise_camera(make, model).display == display


@pytest.mark.parametrize(
    ("raw", "maker"),
    [
        ("CASIO COMPUTER CO.,LTD.", "Casio"),
        ("OLYMPUS OPTICAL CO.,LTD", "Olympus"),
        ("OLYMPUS IMAGING CORP.", "Olympus"),
        ("EASTMAN KODAK COMPANY", "Kodak"),
        ("NIKON CORPORATION", "Nikon"),
        ("  nikon corporation\x00\x00", "Nikon"),
        ("Polyphony Digital Inc.", "Polyphony Digital Inc."),
    ],
)
def test_normalise_maker(raw, maker):
    assert normalise_maker(raw) == maker


def test_model_with_and_without_maker_prefix_match():
    assert same_camera(
        normalise_camera("Canon", "Canon PowerShot A80"), normalise_camera("Canon", "PowerShot A80")
    )


@pytest.mark.parametrize(
    ("argument", "exif_make", "exif_model"),
    [
        ("Canon PowerShot A80", "Canon", "Canon PowerShot A80"),
        ("canon  powershot a80", "Canon", "Canon PowerShot A80"),
        ("Olympus E-420", "OLYMPUS IMAGING CORP.", "E-420"),
        ("OLYMPUS IMAGING CORP. E-420", "OLYMPUS IMAGING CORP.", "E-420"),
        ("Nikon D300", "NIKON CORPORATION", "NIKON D300"),
        ("Kodak DX4900", "EASTMAN KODAK COMPANY", "KODAK DX4900 ZOOM DIGITAL CAMERA"),
        ("Casio EX-Z3", "CASIO COMPUTER CO.,LTD", "EX-Z3"),
        ("Jolla Jolla", "Jolla", "Jolla"),
    ],
)
def test_examiner_argument_matches_exif(argument, exif_make, exif_model):
    assert same_camera(parse_camera_argument(argument), normalise_camera(exif_make, exif_model))


def test_parse_camera_argument_splits_known_multiword_maker():
    name = parse_camera_argument("Konica Minolta DiMAGE Z3")
    assert (name.make, name.model) == ("Konica Minolta", "DiMAGE Z3")


def test_lensfun_short_model_name_is_an_alias():
    # lensfun lists "Canon PowerShot A80" with English name "PowerShot A80", and
    # Kodak's EXIF "Kodak CX6330 Zoom Digital Camera" as "Kodak CX6330".
    assert same_camera(
        parse_camera_argument("Kodak CX6330"),
        normalise_camera("EASTMAN KODAK COMPANY", "KODAK CX6330 ZOOM DIGITAL CAMERA"),
    )


@pytest.mark.parametrize(
    ("a", "b"),
    [
        (("Canon", "Canon PowerShot G2"), ("Canon", "Canon PowerShot G9")),
        (("NIKON", "E950"), ("NIKON", "E775")),
        (("Canon", "Canon EOS 40D"), ("NIKON CORPORATION", "NIKON D300")),
        (("Canon", "Canon DIGITAL IXUS 40"), ("Canon", "Canon DIGITAL IXUS 400")),
    ],
)
def test_different_cameras_do_not_match(a, b):
    assert not same_camera(normalise_camera(*a), normalise_camera(*b))


def test_units_compared_only_when_both_given():
    plain = normalise_camera("Canon", "PowerShot A80")
    unit_a = normalise_camera("Canon", "PowerShot A80", unit="SN 123")
    unit_b = normalise_camera("Canon", "PowerShot A80", unit="SN 456")
    assert same_camera(plain, unit_a)
    assert same_camera(unit_a, normalise_camera("Canon", "PowerShot A80", unit="sn  123"))
    assert not same_camera(unit_a, unit_b)


def test_missing_make_is_taken_from_model():
    assert normalise_camera(None, "Canon PowerShot A80") == CameraName(
        "Canon", "PowerShot A80", "Canon PowerShot A80"
    )


@pytest.mark.parametrize("bad", ["", "   ", "Canon"])
def test_parse_camera_argument_rejects_missing_model(bad):
    with pytest.raises(ValueError, match=r"camera|model"):
        parse_camera_argument(bad)


def test_blank_model_is_rejected():
    with pytest.raises(ValueError, match="model"):
        normalise_camera("Canon", "  ")
